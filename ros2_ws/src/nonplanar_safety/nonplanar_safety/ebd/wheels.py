"""The four wheels and the body forces shared by the wheel-load estimation and the brake allocation.

Wheel index groups (:data:`FRONT`, :data:`REAR`; the indices FL..RR are :mod:`nonplanar_safety.vehicle`'s), indices into
body-frame 3-vectors (:data:`X`, :data:`Y`, :data:`Z`), the contact-patch positions (:func:`wheel_positions`), the aero
force (:func:`aero_force`), the net tire force from the accelerometer (:func:`tire_force`) and the plausibility check
of the wheel spin inertia against the vehicle mass (:func:`check_wheel_inertia`).
"""

from __future__ import annotations

import math

import numpy as np

from nonplanar_safety.ebd_params import EbdParams, EbdParamsError
from nonplanar_safety.vehicle import FL, FR, RL, RR, VehicleParams

from .inputs import checked_scalar, checked_vector

__all__ = [
    'FRONT',
    'MAX_WHEEL_INERTIA_MASS_FRACTION',
    'REAR',
    'X',
    'Y',
    'Z',
    'aero_force',
    'check_wheel_inertia',
    'tire_force',
    'wheel_positions',
]

#: Indices into body-frame 3-vectors.
X, Y, Z = range(3)
#: Wheel indices of the front and of the rear axle.
FRONT = (FL, FR)
REAR = (RL, RR)
#: Largest equivalent mass of the four wheels' spin, 4 I_w / r^2, as a fraction of the vehicle mass (a car's is
#: about 3 %: 4 x 1.2 kg m^2 / 0.31^2 m^2 = 50 kg of 1500 kg); beyond it the rigid-body force balance the
#: allocation rests on no longer describes the vehicle.
MAX_WHEEL_INERTIA_MASS_FRACTION = 0.5


def check_wheel_inertia(vehicle: VehicleParams, params: EbdParams) -> None:
    """Raise :class:`EbdParamsError` naming ``wheel_inertia`` when 4 I_w / r^2 exceeds
    :data:`MAX_WHEEL_INERTIA_MASS_FRACTION` of the vehicle mass (the ebd_node refuses such a parameter set; the
    allocator itself accepts it and still keeps every torque within its limit)."""
    equivalent = 4.0 * params.wheel_inertia / params.rolling_radius**2
    if equivalent > MAX_WHEEL_INERTIA_MASS_FRACTION * vehicle.mass:
        raise EbdParamsError(
            f'wheel_inertia: {params.wheel_inertia:g} kg m^2 on a {params.rolling_radius:g} m wheel is an equivalent '
            f'mass 4 I_w / r^2 = {equivalent:.4g} kg, more than {MAX_WHEEL_INERTIA_MASS_FRACTION:g} x the vehicle '
            f'mass {vehicle.mass:g} kg'
        )


def wheel_positions(vehicle: VehicleParams) -> np.ndarray:
    """Contact-patch positions relative to the CoM in body axes, shape (4, 3) [m], order fl, fr, rl, rr."""
    lf, lr, tf, tr, h = (
        vehicle.l_front,
        vehicle.l_rear,
        vehicle.half_track_front,
        vehicle.half_track_rear,
        vehicle.com_height,
    )
    pos = np.empty((4, 3))
    pos[FL] = (lf, tf, -h)
    pos[FR] = (lf, -tf, -h)
    pos[RL] = (-lr, tr, -h)
    pos[RR] = (-lr, -tr, -h)
    return pos


def aero_force(vehicle: VehicleParams, speed: float, lateral_speed: float = 0.0) -> np.ndarray:
    """Aero force on the body in body axes, shape (3,) [N].

    With body velocity ``(v1, v2) = (speed, lateral_speed)`` [m/s]: drag ``-c_d |v| (v1, v2, 0)``
    opposing the velocity, downforce ``-c_l |v|^2`` along e3 (the model of the operating limits and
    of the simulator). With ``lateral_speed = 0`` the drag is ``-c_d v|v|`` along body x.
    """
    mag = math.hypot(speed, lateral_speed)
    cd = vehicle.drag_coefficient * mag
    return np.array([-cd * speed, -cd * lateral_speed, -vehicle.lift_coefficient * mag * mag])


def tire_force(vehicle: VehicleParams, accel, speed: float, lateral_speed: float = 0.0) -> np.ndarray:
    """Net tire force in body axes (3,) [N] from the specific force ``accel`` (3,) [m/s^2] and the body speeds
    [m/s]: ``m a - F_aero`` (what :class:`LoadEstimate` carries as ``tire_force``). Raises :class:`EbdInputError`
    on NaN/Inf or a wrong shape."""
    a = checked_vector('accel', accel, 3)
    return vehicle.mass * a - aero_force(
        vehicle, checked_scalar('speed', speed), checked_scalar('lateral_speed', lateral_speed)
    )
