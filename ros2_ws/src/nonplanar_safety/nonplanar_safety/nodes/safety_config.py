"""safety_node's parameters (:data:`NODE_PARAMS`) and their check and conversion to :class:`SafetyConfig`.

Apart from the node (:mod:`.safety_node`) so that what builds the node's planner from parameter values (the replay
check, the parameter documentation) imports this and not the node module.
"""

from __future__ import annotations

from dataclasses import dataclass

from nonplanar_msgs_py.contract import BODY_FRAME, MAP_FRAME, ROAD_PATCH_MAX_POINTS, ROAD_PATCH_MAX_SPAN

from ..adherence import AdherencePolicy
from ..limits import ROAD_MODELS
from ..margins import MAX_ACTUATION_DELAY_S, MIN_FRICTION_UTILISATION, SafetyMargins
from ..planner import (
    BRAKE_RELEASE_FRICTION_LIMIT,
    BRAKE_RELEASE_MODES,
    MAX_TIME_LIMIT_S,
    TIME_LIMIT_FLOOR_S,
    TIME_LIMIT_PER_STAGE_S,
    PlannerSettings,
    min_time_limit,
)
from ..stages import FOLLOW_MODES, MAX_HORIZON, REALTIME_MAX_STAGES, StageConfig
from .parameters import (
    HARDWARE_ID_PARAM,
    ODOM_TIMEOUT_PARAM,
    PEDAL_TIMEOUT_PARAM,
    ParamSpec,
    check_delays,
    vehicle_from_values,
)

__all__ = ['DEFAULT_MARGINS', 'NODE_PARAMS', 'SOLVER_BUDGETS', 'SafetyConfig', 'build_config']

#: The shipped margins (:class:`~nonplanar_safety.margins.SafetyMargins` defaults): the parameters' defaults.
DEFAULT_MARGINS = SafetyMargins()
#: Values of ``solver_budget`` (module docstring).
SOLVER_BUDGETS = ('wall_clock', 'iterations')

NODE_PARAMS = (
    ParamSpec(
        'rate_hz',
        20.0,
        'Planning rate [Hz] (node clock: sim time works); its period must be >= solver_time_limit',
        lo=0.5,
        hi=1.0 / TIME_LIMIT_FLOOR_S,
    ),
    ParamSpec('horizon', 120.0, 'Planning horizon along the road [m]', lo=1.0, hi=MAX_HORIZON),
    ParamSpec(
        'stages',
        100,
        f'Number of stages N of the SOCP (at most {REALTIME_MAX_STAGES}: the solve takes about 25 us per stage)',
        lo=2,
        hi=REALTIME_MAX_STAGES,
    ),
    ParamSpec('road_model', 'nonplanar', 'Road model of the constraints', choices=ROAD_MODELS),
    ParamSpec('follow', 'lane', 'Stages along the lane centre or the current lateral offset', choices=FOLLOW_MODES),
    ODOM_TIMEOUT_PARAM,
    ParamSpec(
        'imu_timeout',
        0.2,
        'IMU older than this is stale [s]; 0.2: 20-80 periods of a 100-400 Hz IMU, above the 50-90 ms gaps of a '
        'Python publisher',
        lo=0.001,
        hi=60.0,
    ),
    PEDAL_TIMEOUT_PARAM,
    ParamSpec(
        'patch_timeout',
        1.0,
        'Road patch older than this is stale [s]; 1.0: 10 periods of the 10 Hz road_map_node',
        lo=0.001,
        hi=600.0,
    ),
    ParamSpec(
        'estimate_timeout',
        0.5,
        'Friction estimate older than this is ignored [s] (the map and mu apply); 0.5: 10 periods of a 20 Hz estimator',
        lo=0.001,
        hi=60.0,
    ),
    ParamSpec(
        'estimate_min_confidence',
        0.5,
        'A friction estimate is planned with only at this confidence or above (then the lower of it and the '
        "map's mu where it applies, and it alone where the map states none)",
        lo=0.0,
        hi=1.0,
    ),
    ParamSpec('pedal_delay', 0.0, 'Plan with the latest pedal stamped <= cycle time - this [s]', lo=0.0, hi=1.0),
    ParamSpec('patch_delay', 0.0, 'Plan on the latest patch stamped <= cycle time - this [s]', lo=0.0, hi=1.0),
    ParamSpec(
        'solver_time_limit',
        0.05,
        f'Clarabel time limit per solve [s] with solver_budget wall_clock; at least {TIME_LIMIT_FLOOR_S * 1e3:g} '
        f'ms + {TIME_LIMIT_PER_STAGE_S * 1e3:g} ms per stage (4x the measured solve time, else most cycles end in '
        'a fallback) and at most the period 1 / rate_hz',
        lo=TIME_LIMIT_FLOOR_S,
        hi=MAX_TIME_LIMIT_S,
    ),
    ParamSpec(
        'solver_budget',
        'wall_clock',
        'Budget of each solve: wall_clock (solver_time_limit) or iterations (no wall-clock limit: the iteration '
        'limit only, deterministic; for lockstep simulation on sim time)',
        choices=SOLVER_BUDGETS,
    ),
    ParamSpec(
        'sample_window',
        0.02,
        'On sim time, read odom / imu / pedal only this long before a cycle [s] (SampledInputs); 0 = every message',
        lo=0.0,
        hi=1.0,
    ),
    ParamSpec(
        'map_frame', MAP_FRAME, 'World frame of odometry and road patch: other frames are rejected', read_only=True
    ),
    ParamSpec(
        'base_frame', BODY_FRAME, 'Body frame of odometry twist and IMU: other frames are rejected', read_only=True
    ),
    ParamSpec(
        'patch_max_points',
        50_000,
        'Road patches with more grid points are rejected before their data is converted (bounds the work per patch)',
        lo=4,
        hi=ROAD_PATCH_MAX_POINTS,
    ),
    ParamSpec(
        'patch_max_length',
        5000.0,
        'Road patches spanning more s than this are rejected [m] (bounds the localizer search per patch)',
        lo=10.0,
        hi=ROAD_PATCH_MAX_SPAN,
    ),
    ParamSpec(
        'heartbeat_period',
        1.0,
        'Wall-clock period [s] after which an active node without a planning cycle says so on /diagnostics',
        lo=0.1,
        hi=60.0,
    ),
    ParamSpec(
        'friction_utilisation',
        DEFAULT_MARGINS.friction_utilisation,
        'Fraction of the road mu the planned friction cone uses (a reserve for the tire and the load estimate; '
        '1: the full cone, the paper)',
        lo=MIN_FRICTION_UTILISATION,
        hi=1.0,
    ),
    ParamSpec(
        'actuation_delay',
        DEFAULT_MARGINS.actuation_delay,
        'Time until a command takes effect (brake lag plus latency) [s]: the plan starts at the state predicted this '
        'far ahead at the IMU-measured acceleration (0: no prediction, the paper)',
        lo=0.0,
        hi=MAX_ACTUATION_DELAY_S,
    ),
    ParamSpec(
        'brake_release',
        BRAKE_RELEASE_FRICTION_LIMIT,
        "When the correction may release the driver's brake (F1 - B > 0): friction_limit (only when the driver's "
        'command violates the friction cone or a wheel load, to keep grip as ABS/ESC do, or would brake below the '
        "bank's lowest safe speed v_min; never more than the driver's braking), never, or always (the plan as solved)",
        choices=BRAKE_RELEASE_MODES,
    ),
    ParamSpec('autostart', True, 'Configure and activate at start-up (managed node)', read_only=True),
    HARDWARE_ID_PARAM,
)


@dataclass(frozen=True)
class SafetyConfig:
    vehicle: object
    stage_config: StageConfig
    settings: PlannerSettings
    road_model: str
    rate_hz: float
    timeouts: dict
    sample_window: float
    delays_ns: dict
    frames: tuple[str, str]  #: (map_frame, base_frame)
    patch_limits: tuple[int, float]  #: (patch_max_points, patch_max_length [m])
    heartbeat_period: float
    margins: SafetyMargins
    adherence: AdherencePolicy  #: the vehicle's mu where nothing else is known, the estimate's threshold


def _check_combinations(v: dict) -> None:
    """ValueError naming the parameters for a combination that leaves the node useless."""
    check_delays(v, ('pedal', 'patch'))
    if v['solver_budget'] != 'wall_clock':  # no wall-clock limit: nothing to compare with the period
        return
    need = min_time_limit(v['stages'])
    if v['solver_time_limit'] < need:
        raise ValueError(
            f'solver_time_limit: {v["solver_time_limit"]:g} s is too short for {v["stages"]} stages (at least '
            f'{need:g} s, else the solver may not finish and every cycle ends in the maximum-braking fallback)'
        )
    period = 1.0 / v['rate_hz']
    if v['solver_time_limit'] > period:
        raise ValueError(
            f'solver_time_limit: {v["solver_time_limit"]:g} s is longer than the planning period 1 / rate_hz = '
            f'{period:g} s (lower rate_hz or the time limit)'
        )


def build_config(v: dict) -> SafetyConfig:
    """SafetyConfig from parameter values; ValueError naming the parameter(s) when invalid or useless together."""
    _check_combinations(v)
    vehicle = vehicle_from_values(v)
    return SafetyConfig(
        vehicle=vehicle,
        stage_config=StageConfig(horizon=v['horizon'], n_stages=v['stages'], follow=v['follow']),
        settings=PlannerSettings(
            time_limit=v['solver_time_limit'] if v['solver_budget'] == 'wall_clock' else None,
            brake_release=v['brake_release'],
        ),
        road_model=v['road_model'],
        rate_hz=v['rate_hz'],
        timeouts={k: v[f'{k}_timeout'] for k in ('odom', 'imu', 'pedal', 'patch', 'estimate')},
        sample_window=v['sample_window'],
        delays_ns={'pedal': round(v['pedal_delay'] * 1e9), 'patch': round(v['patch_delay'] * 1e9)},
        frames=(v['map_frame'], v['base_frame']),
        patch_limits=(v['patch_max_points'], v['patch_max_length']),
        heartbeat_period=v['heartbeat_period'],
        margins=SafetyMargins(friction_utilisation=v['friction_utilisation'], actuation_delay=v['actuation_delay']),
        adherence=AdherencePolicy(vehicle.mu, v['estimate_min_confidence']),
    )
