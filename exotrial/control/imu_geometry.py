"""The geometry of the paper's two-axis IMU (§2.1, note 1): what its linear accelerometer axes
read for a motion of the arm, and the angular acceleration back from them. See
:mod:`exotrial.device.imu` for the model; the simulated IMU (sim/rig.py) and the host's
conversion (device/imu.py) share these functions.
"""

from __future__ import annotations

import math

G = 9.81  # m/s²


def axes_from_motion(theta: float, omega: float, acc: float, radius_m: float,
                     mount_deg: float = 0.0) -> tuple[float, float]:
    """(f_x, f_y), m/s²: what the two axes read for this motion (the simulated IMU)."""
    f_t = radius_m * acc + G * math.sin(theta)
    f_r = -radius_m * omega * omega - G * math.cos(theta)
    c, s = math.cos(math.radians(mount_deg)), math.sin(math.radians(mount_deg))
    return c * f_t - s * f_r, s * f_t + c * f_r


def angular_from_axes(f_x: float, f_y: float, theta: float, omega: float, radius_m: float,
                      mount_deg: float = 0.0) -> float:
    """θ̈ (rad/s²) from the two axes, gravity and centripetal removed with θ and θ̇."""
    c, s = math.cos(math.radians(mount_deg)), math.sin(math.radians(mount_deg))
    f_t = c * f_x + s * f_y
    return (f_t - G * math.sin(theta)) / radius_m


def radial_residual(f_x: float, f_y: float, theta: float, omega: float, radius_m: float,
                    mount_deg: float = 0.0) -> float:
    """What the radial axis reads beyond gravity and the centripetal term (≈ 0 when the
    radius and mounting angle in the rig file are right)."""
    c, s = math.cos(math.radians(mount_deg)), math.sin(math.radians(mount_deg))
    f_r = -s * f_x + c * f_y
    return f_r + radius_m * omega * omega + G * math.cos(theta)
