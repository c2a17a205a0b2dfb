"""Electronic brakeforce distribution (EBD) from accelerometer data: ROS-free core.

Two parts, after the EBD paragraph of the paper (../shared/paper, section "Simulation Environment"):

1. :class:`WheelLoadEstimator` (:mod:`nonplanar_safety.ebd.load_estimation`) - the four wheel normal loads from the
   IMU.
2. :class:`BrakeAllocator` (:mod:`nonplanar_safety.ebd.allocation`) - a target total brake force and yaw moment
   distributed over the four wheels as a QP solved with OSQP.

:class:`ElectronicBrakeforceDistribution` (:mod:`nonplanar_safety.ebd.distribution`) chains the two for a node. The
wheel geometry and body forces both use are in :mod:`nonplanar_safety.ebd.wheels`, the input checks in
:mod:`nonplanar_safety.ebd.inputs`; the parameters are :class:`~nonplanar_safety.ebd_params.EbdParams`.
"""

from nonplanar_safety.ebd_params import EbdParams, EbdParamsError

from .allocation import AllocationStatus, BrakeAllocation, BrakeAllocator
from .distribution import EbdOutput, ElectronicBrakeforceDistribution
from .inputs import EbdInputError
from .load_estimation import LoadEstimate, WheelLoadEstimator, estimate_wheel_loads
from .wheels import (
    FRONT,
    MAX_WHEEL_INERTIA_MASS_FRACTION,
    REAR,
    aero_force,
    check_wheel_inertia,
    tire_force,
    wheel_positions,
)

__all__ = [
    'FRONT',
    'MAX_WHEEL_INERTIA_MASS_FRACTION',
    'REAR',
    'AllocationStatus',
    'BrakeAllocation',
    'BrakeAllocator',
    'EbdInputError',
    'EbdOutput',
    'EbdParams',
    'EbdParamsError',
    'ElectronicBrakeforceDistribution',
    'LoadEstimate',
    'WheelLoadEstimator',
    'aero_force',
    'check_wheel_inertia',
    'estimate_wheel_loads',
    'tire_force',
    'wheel_positions',
]
