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

**One source.** The checks are the compiled functions of :mod:`exotrial.kernel.checks`
(``safety_check``, ``cross_check``, ``sensor_stale``): the real rig's loop, calling them from
Python every tick, and every simulation, running them inside the compiled tick, are guarded by
the same code. :class:`Safety` is a named view over their state (``f``, laid out by the
kernel's names, and the energy window ``ebuf``; together :attr:`Safety.arrays`), and the
home of trips raised in Python (the operator, the watchdog, a backend's fault, deadline
misses).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..jit.layout import array
from ..kernel import checks as kc
from ..kernel.state import SAF_LIMITS, Guard, Saf
from ..trips import (  # noqa: F401 - the trip codes, read as safety.X across the package
    ANGLE_HARD,
    ANGLE_LIMIT,
    DEADLINE,
    ENERGY,
    NONFINITE,
    OPERATOR,
    OSCILLATION,
    RIG,
    SATURATED,
    SENSOR,
    SENSOR_IMPLAUSIBLE,
    SENSOR_STALE,
    STALE,
    TRIP_NAMES,
    VELOCITY,
    WATCHDOG,
)
from .limits import SafetyLimits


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


#: the values each compiled trip keeps (kernel/checks.py), named by their Saf members
TRIP_VALUES = {NONFINITE: (Saf.v_tau, Saf.v_theta, Saf.v_omega, Saf.v_tau_s),
               VELOCITY: (Saf.v_omega,), SENSOR: (Saf.v_tau_s, Saf.v_theta),
               ANGLE_HARD: (Saf.v_theta,), STALE: (Saf.v_tau, Saf.v_unchanged_s),
               ENERGY: (Saf.v_energy_J,), OSCILLATION: (Saf.v_rms_Nm,),
               SENSOR_IMPLAUSIBLE: (Saf.v_imu_err, Saf.v_torque_err),
               SENSOR_STALE: (Saf.v_torque_age_ms, Saf.v_imu_age_ms)}
#: the members a reset clears: all but the limits
_CLEARED = np.array([m for m in Saf if m not in SAF_LIMITS], dtype=np.int64)


def _detail(code: int, f: np.ndarray, dt: float) -> str:
    """The words for a compiled trip that has them: which sensor, how far off, for how long."""
    which, a_enc = f[Saf.v_which], f[Saf.v_a_enc]
    if code == SENSOR_IMPLAUSIBLE and which == 1.0:
        return (f"IMU {f[Saf.v_imu_err] + a_enc:+.1f} rad/s² against the encoder's "
                f"{a_enc:+.1f} for {f[Saf.v_ticks] * dt * 1e3:.0f} ms")
    if code == SENSOR_IMPLAUSIBLE:
        return (f"torque sensor {f[Saf.v_torque_err]:+.2f} N·m off the drive model's "
                f"prediction for {f[Saf.v_ticks] * dt * 1e3:.0f} ms")
    if code == SENSOR_STALE:
        name = "torque sensor" if which == 1.0 else "IMU"
        return f"{name}: no new value for {f[Saf.v_age_s] * 1e3:.1f} ms"
    return ""


def limits_array(lim: SafetyLimits, dt: float) -> np.ndarray:
    """The compiled safety's state, its limits filled in (kernel/state.py's layout)."""
    f = array(Saf, TORQUE_LIMIT=lim.torque_limit, ANGLE_MIN=lim.angle_min,
              ANGLE_MAX=lim.angle_max, VEL_LIMIT=lim.velocity_limit,
              E_BUDGET=lim.energy_budget_J, OSC_RMS=lim.osc_rms_Nm, STALE_S=lim.stale_s,
              STALE_TORQUE=lim.stale_torque_Nm, HARD_MARGIN=lim.hard_margin_rad,
              A_OSC=1.0 - math.exp(-2 * math.pi * lim.osc_cutoff_hz * dt),
              K_OSC=dt / lim.osc_window_s, TORQUE_MAX_AGE=lim.torque_max_age_s,
              IMU_MAX_AGE=lim.imu_max_age_s, IMU_DISAGREE=lim.imu_disagree_max,
              TORQUE_DISAGREE=lim.torque_disagree_max, PLAUS_FOR=lim.plausible_for_s)
    return f


class Safety:
    """The safety of one loop: limits, detectors, the latched trip (see the module docstring)."""

    __slots__ = ("lim", "dt", "f", "ebuf", "arrays", "_trip")

    def __init__(self, limits: SafetyLimits, dt: float):
        self.lim, self.dt = limits, dt
        self.f = limits_array(limits, dt)
        self.ebuf = np.zeros(max(1, round(limits.energy_window_s / dt)))
        self.arrays = Guard(self.f, self.ebuf)  #: the bundle the compiled checks take
        self.reset()

    def reset(self) -> None:
        """Clear a latched trip (explicit operator action) and the detectors' memory."""
        f = self.f
        f[_CLEARED] = 0.0
        f[Saf.LAST_THETA] = math.nan
        self.ebuf[:] = 0.0
        self._trip: Trip | None = None

    # ---- the state, by name --------------------------------------------------------------
    @property
    def tripped(self) -> Trip | None:
        """The first trip since the last reset, with its values (None: none)."""
        code = int(self.f[Saf.TRIP_CODE])
        if code == 0:
            return None
        if self._trip is None:  # tripped in compiled code: its record from the state
            f = self.f
            values = {m.name.removeprefix("v_"): float(f[m]) for m in TRIP_VALUES.get(code, ())}
            self._trip = Trip(code, float(f[Saf.TRIP_T]), values, _detail(code, f, self.dt))
        return self._trip

    @property
    def flags(self) -> int:
        """Every trip's bit since the last reset, and this tick's ANGLE_LIMIT / SATURATED."""
        return int(self.f[Saf.FLAGS])

    @property
    def hold_zero(self) -> bool:
        """A controlled end without a fault (abort): torque 0 from now."""
        return self.f[Saf.HOLD_ZERO] != 0.0

    @hold_zero.setter
    def hold_zero(self, on: bool) -> None:
        self.f[Saf.HOLD_ZERO] = 1.0 if on else 0.0

    @property
    def peak_energy_J(self) -> float:
        """The passivity observer's largest window energy (for setting budgets)."""
        return float(self.f[Saf.PEAK_E])

    @property
    def peak_osc_Nm(self) -> float:
        """The oscillation detector's largest RMS."""
        return float(self.f[Saf.PEAK_OSC])

    # ---- the checks ----------------------------------------------------------------------
    def trip(self, code: int, t: float, **values: float) -> None:
        """A trip raised in Python (operator, watchdog, deadline, a backend's fault): kept
        with its values if it is the first; its bit set either way."""
        first = self.f[Saf.TRIP_CODE] == 0.0
        kc.trip(self.f, code, float(t))
        if first:
            self._trip = Trip(code, float(t), dict(values))

    def check(self, t: float, tau: float, theta: float, omega: float, tau_s: float,
              tau_ic: float, dt: float) -> float:
        """Return the torque that may be sent (0 once tripped). ``dt`` is the real elapsed time."""
        return kc.safety_check(self.arrays, float(t), float(tau), float(theta), float(omega),
                               float(tau_s), float(tau_ic), float(dt))

    def stale(self, t: float, coupled: bool, age_tau: float, age_imu: float) -> None:
        """SENSOR_STALE: a sensor the trial needs has sent nothing new for too long."""
        kc.sensor_stale(self.f, float(t), bool(coupled), float(age_tau), float(age_imu))
