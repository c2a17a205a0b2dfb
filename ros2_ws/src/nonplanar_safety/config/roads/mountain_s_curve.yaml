# Example road in the OpenDRIVE-like format of nonplanar_safety.road.road_yaml (sign conventions:
# docs/conventions.md). A two-lane mountain road: clothoid into a left curve, an S-bend through a spiral whose curvature
# changes sign, a right curve, clothoid out; a grade that steepens and then eases (cubic elevation); on-camber
# superelevation that rolls over between the curves (C1 cubic ramps); and a parabolic crown (shape).
name: mountain_s_curve
lane_width: 3.5
lane_offset: -1.75          # driving lane is the right lane; the reference line is the crown (road centre)
half_width: 6.0
planView:
  - {type: line, length: 30, x: 0.0, y: 0.0, hdg: 0.0}
  - {type: spiral, length: 20, curvStart: 0.0, curvEnd: 0.025}
  - {type: arc, length: 40, curvature: 0.025}
  - {type: spiral, length: 20, curvStart: 0.025, curvEnd: -0.02}   # S-bend: curvature changes sign
  - {type: arc, length: 30, curvature: -0.02}
  - {type: spiral, length: 15, curvStart: -0.02, curvEnd: 0.0}
  - {type: line, length: 25}
elevationProfile:           # z = a + b ds + c ds^2 + d ds^3, ds = s - s_record (C1 at s = 60)
  - {s: 0, a: 0.0, b: 0.02, c: 0.0005, d: -0.000005}
  - {s: 60, a: 1.92, b: 0.026, c: -0.0004, d: 0.000001}
lateralProfile:
  superelevation:           # [rad]; negative = left edge down = on-camber in the left curve
    - {s: 0, a: 0.0}
    - {s: 30, a: 0.0, b: 0.0, c: -0.0006, d: 0.00002}       # 0 -> -0.08 over 20 m (smoothstep, C1)
    - {s: 50, a: -0.08}
    - {s: 90, a: -0.08, b: 0.0, c: 0.00105, d: -0.000035}   # -0.08 -> +0.06 over 20 m (right curve on-camber)
    - {s: 110, a: 0.06}
    - {s: 130, a: 0.06, b: 0.0, c: -0.00045, d: 0.000015}   # +0.06 -> 0 over 20 m
    - {s: 150, a: 0.0}
  shape:                    # h(y) = a + b dt + c dt^2 + d dt^3, dt = y - t_record: crown, apex at y = 0
    - {t: -6.0, a: -0.144, b: 0.048, c: -0.004}             # = -0.004 y^2 for y < 0 (right half)
    - {t: 0.0, a: 0.0, b: 0.0, c: -0.003}                   # = -0.003 y^2 for y > 0 (C1 at the crown)
