# The built-in 'uturn' (radius 25 m, 180 deg, 30 % off-camber, 60 m straight before, 40 m after) with a wet patch:
# the road states mu 0.9, and 0.4 on 20 m of the arc (s 90..110 m). Format: docs/conventions.md (Road YAML format).
# The planner slows for the patch (nonplanar-envelope --road this file: 4.69 m/s there at mu 0.4), and the simulator
# takes the road's friction as the truth unless its mu_profile says otherwise.
name: uturn_wet_patch
lane_width: 3.5
lane_offset: 0.0
half_width: 6.0
planView:
  - {type: line, length: 60.0, x: 0.0, y: 0.0, hdg: 0.0}
  - {type: arc, length: 78.53981633974483, curvature: 0.04}
  - {type: line, length: 40.0}
lateralProfile:
  superelevation:   # 0 -> 0.2915 rad (30 % cross slope, left edge up: off-camber in this left turn) over 20 m, C1
    - {s: 0.0, a: 0.0}
    - {s: 40.0, a: 0.0, b: 0.0, c: 0.0021859259585840034, d: -7.286419861946678e-05}
    - {s: 60.0, a: 0.2914567944778671}
    - {s: 138.53981633974485, a: 0.2914567944778671, b: 0.0, c: -0.0021859259585840034, d: 7.286419861946678e-05}
    - {s: 158.53981633974485, a: 0.0}
friction:
  - {s: 0.0, mu: 0.9}
  - {s: 90.0, mu: 0.4}
  - {s: 110.0, mu: 0.9}
