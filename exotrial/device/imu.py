"""The paper's IMU: angular acceleration from two linear accelerometer axes (§2.1, note 1).

The MT9 sits on the arm at ``radius_m`` from the knee axis with two accelerometer axes in the
arm's plane of rotation. An accelerometer measures specific force (acceleration minus gravity).
In the arm's frame, with θ from hanging (0 = hanging, positive in the direction of positive
torque), the tangential axis t (positive with θ) and the radial axis r (outward, away from the
axis) read::

    f_t = r θ̈ + g sin θ            f_r = -r θ̇² - g cos θ

The sensor's own axes (x, y) are (t, r) turned by its mounting angle φ. With the encoder's angle
θ and velocity θ̇ both axes are rotated back, gravity and the centripetal term removed, and
``θ̈ = (f_t - g sin θ) / r``; the radial axis, which carries no θ̈, is the mounting check
(:func:`radial_residual`). ``mode: angular`` rigs deliver θ̈ directly and skip all of this.
"""

from __future__ import annotations

from ..control.imu_geometry import angular_from_axes, radial_residual
from .backend import RigWrapper, TwoAxisRig


class TwoAxisImu(RigWrapper):
    """A rig whose IMU delivers two linear axes (``imu_linear()``), seen by the loop as one
    that delivers angular acceleration: ``read()`` converts, everything else is the rig's.

    The rotation back to (t, r) leaves the centripetal term on the radial axis only, so θ̈ needs
    the encoder's angle alone; θ̇ (the encoder's, smoothed tick differences) serves the radial
    check (``radial``, the last sample's residual)."""

    def __init__(self, rig: TwoAxisRig, radius_m: float, mount_deg: float = 0.0):
        super().__init__(rig)
        self.inner: TwoAxisRig = rig
        self.radius_m, self.mount_deg = radius_m, mount_deg
        self._theta_prev = 0.0
        self._omega = 0.0
        self._acc = 0.0
        self._axes_prev: tuple[float, float] | None = None
        self.radial = 0.0

    def start_trial(self, coupled: bool, sprint: bool) -> None:
        self.inner.start_trial(coupled, sprint)
        self._axes_prev = None
        self._theta_prev, self._omega, self._acc = 0.0, 0.0, 0.0

    def read(self) -> tuple[float, float, float, float]:
        theta, tau_s, _acc, gyro = self.inner.read()
        dt = self.inner.dt
        self._omega = 0.8 * self._omega + 0.2 * (theta - self._theta_prev) / dt
        self._theta_prev = theta
        axes = self.inner.imu_linear()
        if axes != self._axes_prev:  # a new IMU sample: convert it (held until the next)
            self._axes_prev = axes
            self._acc = angular_from_axes(*axes, theta, self._omega, self.radius_m,
                                          self.mount_deg)
            self.radial = radial_residual(*axes, theta, self._omega, self.radius_m,
                                          self.mount_deg)
        return theta, tau_s, self._acc, gyro
