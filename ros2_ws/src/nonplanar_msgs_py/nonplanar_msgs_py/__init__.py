"""nonplanar-safety topic contract: topic names, types, QoS, frames, units and codecs.

Import :mod:`nonplanar_msgs_py.contract` for the table of topics and
:mod:`nonplanar_msgs_py.codecs` for the typed codecs (all raise :class:`CodecError`).
"""

from .codecs import (
    BrakeCorrection,
    BrakePedal,
    ClockTime,
    CodecError,
    DiagnosticEntry,
    DiagnosticReport,
    FrictionEstimate,
    ImuSample,
    LossOfControlEntry,
    LossOfControlReport,
    OdometryState,
    RoadPatch,
    SpeedProfile,
    SteeringCommand,
    TireForces,
    VehicleGroundTruth,
    WheelBrakeCommand,
    WheelGroundTruth,
)
from .contract import (
    BODY_FRAME,
    LATCHED_QOS,
    MAP_FRAME,
    ROAD_PATCH_MAX_COORD,
    ROAD_PATCH_MAX_POINTS,
    ROAD_PATCH_MAX_SPAN,
    ROAD_PATCH_MU_RANGE,
    STREAM_QOS,
    TOPICS,
    topic,
)

__all__ = [
    'BODY_FRAME',
    'LATCHED_QOS',
    'MAP_FRAME',
    'ROAD_PATCH_MAX_COORD',
    'ROAD_PATCH_MAX_POINTS',
    'ROAD_PATCH_MAX_SPAN',
    'ROAD_PATCH_MU_RANGE',
    'STREAM_QOS',
    'TOPICS',
    'BrakeCorrection',
    'BrakePedal',
    'ClockTime',
    'CodecError',
    'DiagnosticEntry',
    'DiagnosticReport',
    'FrictionEstimate',
    'ImuSample',
    'LossOfControlEntry',
    'LossOfControlReport',
    'OdometryState',
    'RoadPatch',
    'SpeedProfile',
    'SteeringCommand',
    'TireForces',
    'VehicleGroundTruth',
    'WheelBrakeCommand',
    'WheelGroundTruth',
    'topic',
]
