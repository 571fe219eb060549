"""Safety inside the control loop: limits, instability trip, latched stop.

Applied to every torque command before it reaches the drive, every tick:

* non-finite command or sensor values -> trip (``NONFINITE``);
* torque saturated at the rig limit (a ceiling a config can lower, never raise);
* angle soft limits: torque pushing further into a limit is zeroed (``ANGLE_LIMIT`` flag);
* velocity beyond the limit -> trip (``VELOCITY``);
* instability trip for the deliberately non-passive ASSIST controller (§4.1):
  - passivity observer on the one active element, the inertia compensator: the energy it put
    into the arm over the last 2 s, ``E = Σ tau_ic·θ̇·dt``, above a budget (``ENERGY``). In
    normal swings this is the reversible ``|I_c|·Δ(θ̇²/2)`` plus the negative damping (Re Z < 0,
    §2.2.3), up to ~17 W in a sprint; a divergence grows it exponentially. The budget (70 J in
    2 s) is 2x the largest value seen over 8 simulated subjects sprinting at I_c down to -0.15;
  - oscillation power above the voluntary band: RMS of the torque command's content above
    ~6 Hz over 0.25 s (``OSCILLATION``), which catches a growing brace/cable-mode oscillation;
* sensor sanity: torque-sensor reading beyond twice the torque limit or an angle beyond ±π
  (a full-scale or garbage value) trips ``SENSOR``; an encoder that does not change for 100 ms
  while more than 4 N·m is commanded (more than the arm's gravity needs) trips ``STALE``;
* hard angle limit (``ANGLE_HARD``): the arm ``hard_margin_rad`` beyond a soft limit means it
  is running away although torque into the limit was zeroed — e.g. the strap came off and the
  non-passive ASSIST controller drives the arm alone (tests/test_worker.py, strap-off);
* in the trial loop (device/trial.py), with these limits: a sensor value older than its limit
  (``SENSOR_STALE``), and the sensors disagreeing with each other, IMU against encoder and
  torque sensor against the drive model (``SENSOR_IMPLAUSIBLE``, device/plausibility.py);
* an operator stop (``OPERATOR``) latches like any trip until :meth:`reset`.

Once tripped, the command is 0 until reset. Every trip records what, when and the values.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

NONFINITE, VELOCITY, ENERGY, OSCILLATION, OPERATOR, WATCHDOG, DEADLINE = (1, 2, 4, 8, 16, 32, 64)
SENSOR, STALE, RIG, ANGLE_HARD, SENSOR_STALE = 1024, 2048, 4096, 8192, 16384
SENSOR_IMPLAUSIBLE = 32768
ANGLE_LIMIT, SATURATED = 256, 512
TRIP_NAMES = {NONFINITE: "non-finite value", VELOCITY: "velocity limit", ENERGY: "energy budget "
              "(passivity observer)", OSCILLATION: "oscillation above the voluntary band",
              OPERATOR: "operator stop", WATCHDOG: "watchdog", DEADLINE: "deadline misses",
              SENSOR: "sensor value out of range", STALE: "encoder frozen under torque",
              RIG: "rig fault", ANGLE_HARD: "arm beyond the hard angle limit",
              SENSOR_STALE: "sensor value stale",
              SENSOR_IMPLAUSIBLE: "sensors disagree"}


@dataclass
class SafetyLimits:
    torque_limit: float = 20.0  # N·m
    angle_min: float = -1.0  # rad
    angle_max: float = 1.4  # rad
    velocity_limit: float = 12.0  # rad/s
    energy_window_s: float = 2.0
    energy_budget_J: float = 70.0
    osc_cutoff_hz: float = 6.0
    osc_window_s: float = 0.25
    osc_rms_Nm: float = 2.5
    stale_s: float = 0.1
    stale_torque_Nm: float = 4.0
    hard_margin_rad: float = 1.0  # beyond the knee's range: only a runaway gets there
    # freshness (SENSOR_STALE): the newest value of each sensor may be this old, s. Defaults:
    # 3 control periods for the torque sensor (one lost frame is tolerated, three are not: at
    # 1 kHz the admittance model would integrate a frozen torque for 3 ms, under 0.1 mrad of
    # reference motion), 2.5 IMU periods (200 Hz) for the IMU. The rig file sets them.
    torque_max_age_s: float = 0.003
    imu_max_age_s: float = 0.0125
    # plausibility (SENSOR_IMPLAUSIBLE, device/plausibility.py): low-passed disagreements
    # beyond these bounds for ``plausible_for_s`` trip. Reasoning with the rig file's fields
    # (device/rigfile.py, SensorLimits), which set them.
    imu_disagree_max: float = 4.0  # rad/s²: IMU against the encoder's second difference
    torque_disagree_max: float = 1.5  # N·m: torque sensor against the drive model
    plausible_for_s: float = 0.25


@dataclass
class Trip:
    code: int
    t: float
    values: dict = field(default_factory=dict)
    detail: str = ""  # words from the backend (e.g. "drive EMCY 0x2310")

    @property
    def reason(self) -> str:
        return TRIP_NAMES.get(self.code, f"fault {self.code}")

    def __str__(self) -> str:
        vals = ", ".join(f"{k}={v:.3g}" for k, v in self.values.items())
        detail = f": {self.detail}" if self.detail else ""
        return f"{self.reason}{detail} at t={self.t:.3f} s" + (f" ({vals})" if vals else "")


class Safety:
    __slots__ = ("lim", "dt", "tripped", "flags", "_e_buf", "_e_i", "_e_sum", "_lp", "_a",
                 "_osc_ms", "_k_osc", "peak_energy_J", "peak_osc_Nm", "_last_theta", "_same_s",
                 "hold_zero")

    def __init__(self, limits: SafetyLimits, dt: float):
        self.lim, self.dt = limits, dt
        n = max(1, round(limits.energy_window_s / dt))
        self._e_buf = [0.0] * n
        self._a = 1.0 - math.exp(-2 * math.pi * limits.osc_cutoff_hz * dt)
        self._k_osc = dt / limits.osc_window_s
        self.reset()

    def reset(self) -> None:
        """Clear a latched trip (explicit operator action) and the detectors' memory."""
        self.tripped: Trip | None = None
        self.hold_zero = False  # a controlled end without a fault (abort): torque 0 from now
        self.flags = 0
        self._e_buf = [0.0] * len(self._e_buf)
        self._e_i = 0
        self._e_sum = 0.0
        self._lp = 0.0
        self._osc_ms = 0.0
        self.peak_energy_J = self.peak_osc_Nm = 0.0  # detector peaks, for setting budgets
        self._last_theta, self._same_s = math.nan, 0.0

    def trip(self, code: int, t: float, **values: float) -> None:
        if self.tripped is None:
            self.tripped = Trip(code, t, values)
        self.flags |= code

    def check(self, t: float, tau: float, theta: float, omega: float, tau_s: float,
              tau_ic: float, dt: float) -> float:
        """Return the torque that may be sent (0 once tripped). ``dt`` is the real elapsed time."""
        lim = self.lim
        self.flags &= ~(ANGLE_LIMIT | SATURATED)
        if not math.isfinite(tau + theta + omega + tau_s):  # any NaN or ±inf makes the sum so
            self.trip(NONFINITE, t, tau=tau, theta=theta, omega=omega, tau_s=tau_s)
            return 0.0
        if abs(omega) > lim.velocity_limit:
            self.trip(VELOCITY, t, omega=omega)
        if abs(tau_s) > 2 * lim.torque_limit or abs(theta) > math.pi:
            self.trip(SENSOR, t, tau_s=tau_s, theta=theta)
        if (theta > lim.angle_max + lim.hard_margin_rad
                or theta < lim.angle_min - lim.hard_margin_rad):
            self.trip(ANGLE_HARD, t, theta=theta)
        self._same_s = self._same_s + dt if theta == self._last_theta else 0.0
        self._last_theta = theta
        if self._same_s >= lim.stale_s and abs(tau) > lim.stale_torque_Nm:
            self.trip(STALE, t, tau=tau, unchanged_s=self._same_s)
        # passivity observer over a sliding window (energy the exo delivers to the user)
        e = tau_ic * omega * dt
        i = self._e_i
        self._e_sum += e - self._e_buf[i]
        self._e_buf[i] = e
        self._e_i = (i + 1) % len(self._e_buf)
        if self._e_sum > self.peak_energy_J:
            self.peak_energy_J = self._e_sum
        if self._e_sum > lim.energy_budget_J:
            self.trip(ENERGY, t, energy_J=self._e_sum)
        # oscillation above the voluntary band
        self._lp += self._a * (tau - self._lp)
        hp = tau - self._lp
        self._osc_ms += self._k_osc * (hp * hp - self._osc_ms)
        if self._osc_ms > self.peak_osc_Nm**2:
            self.peak_osc_Nm = math.sqrt(self._osc_ms)
        if self._osc_ms > lim.osc_rms_Nm**2:
            self.trip(OSCILLATION, t, rms_Nm=math.sqrt(self._osc_ms))
        if self.tripped is not None or self.hold_zero:
            return 0.0
        if tau > lim.torque_limit:
            tau, self.flags = lim.torque_limit, self.flags | SATURATED
        elif tau < -lim.torque_limit:
            tau, self.flags = -lim.torque_limit, self.flags | SATURATED
        if (theta > lim.angle_max and tau > 0) or (theta < lim.angle_min and tau < 0):
            tau, self.flags = 0.0, self.flags | ANGLE_LIMIT
        return tau
