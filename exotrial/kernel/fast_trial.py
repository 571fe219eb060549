"""A trial on the simulated rig run by the compiled loop, its state moved in and out.

:meth:`FastTrial.attach` takes a freshly started :class:`~exotrial.device.trial.TrialLoop`
whose rig is a plain :class:`~exotrial.sim.rig.SimRig` (no injected faults, no commissioning
excitation) and copies every object's state into arrays (:meth:`push`); :meth:`run` ticks in
compiled code; :meth:`pull` writes the state back, so that the plain objects are exactly what
the plain loop would have left (the session, the safety's trip record, the subject's learnt
co-contraction and the noise generators carry on from them). The worker pulls before it
handles a command mid-trial and pushes after.
"""

from __future__ import annotations

import math

import numpy as np

from ..control.controller import Controller
from ..control.design import Design
from ..device import safety as sf
from ..device.trial import CHANNELS, TrialLoop
from ..sim import rig as sim_rig
from . import controller as kc
from . import loop as kl
from . import world as kw
from .controller import CompiledController

_SUBJECT_PARAMS = ("a_max", "a_brake", "v_max", "w", "Omega_comfort", "K_e", "K_p", "K_i",
                   "noise", "brake_threshold", "A_comfort", "prop_tau_s", "K_cc", "B_cc",
                   "cc_share", "cc_s", "learn_s", "tau_c", "lead_share")
_SUBJECT_STATE = ("effort", "integ", "tau", "noise_state", "prop_ms", "p_brake_all",
                  "p_total_all", "hard_time", "difficulty", "_vi", "Omega_ref_seen", "t",
                  "_tick", "cocontraction", "sprint", "I_hat", "b_hat", "omega_prev",
                  "total_prev", "sprinting")
_MECH_STATE = ("th_m", "om_m", "th", "om", "th_h", "om_h", "acc", "acc_h", "tau_s", "tau_b")
_TRIP_VALUES = {sf.NONFINITE: ("tau", "theta", "omega", "tau_s"), sf.VELOCITY: ("omega",),
                sf.SENSOR: ("tau_s", "theta"), sf.ANGLE_HARD: ("theta",),
                sf.STALE: ("tau", "unchanged_s"), sf.ENERGY: ("energy_J",),
                sf.OSCILLATION: ("rms_Nm",), sf.SENSOR_IMPLAUSIBLE: ("imu_err", "torque_err"),
                sf.SENSOR_STALE: ("torque_age_ms", "imu_age_ms")}
#: noise values one tick may draw at most: the rig's (torque + IMU + gyro), the subject's (1)
_DRAWS_PER_TICK = 3


def eligible(loop: TrialLoop) -> bool:
    """The compiled loop covers this trial: the plain simulated rig, nothing injected."""
    rig = loop.rig
    return (type(rig) is sim_rig.SimRig and loop.spec.excitation is None
            and math.isinf(rig.drop_torque_at) and math.isinf(rig.drop_imu_at)
            and not rig.drift and not rig.mech.port_imposed and not rig.waiting
            and isinstance(loop.ctl, (Controller, CompiledController)))


class FastTrial:
    """One trial's state as arrays, and the compiled run of its ticks."""

    def __init__(self, loop: TrialLoop):
        self.loop = loop
        self.out = np.zeros((loop.n, len(CHANNELS)))
        self.sensed = np.zeros(4)
        self.push()

    @classmethod
    def attach(cls, loop: TrialLoop) -> FastTrial | None:
        """The compiled run of ``loop``, or None where only the plain loop will do."""
        return cls(loop) if eligible(loop) else None

    # ---- running ------------------------------------------------------------------------
    @property
    def k(self) -> int:
        return int(self.L[kl.L_K])

    @property
    def tripped(self) -> bool:
        return self.f[kl.TRIP_CODE] != 0.0

    @property
    def difficulty(self) -> bool:
        """The simulated subject's report of difficulty reversing the leg."""
        return self.s[kw.DIFFICULTY] != 0.0

    def status(self) -> dict:
        """The trial's time, I_c and safety flags now (the worker's status message)."""
        L = self.L
        return {"t": float(L[kl.L_T]), "I_c": float(L[kl.L_IC]), "flags": int(self.f[kl.FLAGS])}

    def run(self, until: int, stop_every: int = 0) -> np.ndarray:
        """Tick up to tick ``until`` (exclusive) or a trip; the sample rows made. With
        ``stop_every``, stop at the first multiple of it once the subject reported difficulty
        (see :func:`~exotrial.kernel.loop.run`)."""
        k0, until = self.k, min(until, self.loop.n)  # never past the trial's rows
        n = max(0, until - k0)
        rng, srng = self.loop.rig.rng, self.loop.rig.subject.rng
        g_buf, g_i = rng.block(_DRAWS_PER_TICK * n + 3)
        gs_buf, gs_i = srng.block(n // sim_rig.SUBJECT_EVERY + 2)
        kl.run(until, stop_every, self.L, self.sw, self.swk, self.c, self.lp, self.m, self.r,
               self.s, self.vis, g_buf, g_i, gs_buf, gs_i, self.f, self.ebuf, self.p, self.plp,
               self.ts, self.tbuf, self.sensed, self.out)
        rng.consumed(g_i)
        srng.consumed(gs_i)
        return self.out[k0:self.k]

    # ---- objects -> arrays ---------------------------------------------------------------
    def push(self) -> None:
        """Copy every object's state into the arrays (at attach, after a command)."""
        loop = self.loop
        rig, ctl = loop.rig, loop.ctl
        if isinstance(ctl, CompiledController):
            self.c, self.lp = ctl.c, ctl.lp  # its own state: shared, not copied
        else:
            self.c, self.lp = kc.pack(ctl)
        self.m = _mech_array(rig.mech)
        self.r = _rig_array(rig)
        self.s, self.vis = _subject_arrays(rig.subject)
        self.f, self.ebuf = _safety_arrays(loop.safety)
        self.p, self.plp = _plausibility_arrays(loop.plausibility)
        self.ts, self.tbuf = _task_arrays(loop.task)
        self.L = np.array([loop.dt, loop.n, loop.k, loop.t, loop.I_c, loop.theta_imu,
                           loop.spec.coupled, loop.spec.tau_offset, loop.spec.imu_bias,
                           *loop._fresh, 0.0])
        self.sw = np.array(loop._switch, dtype=float).reshape(-1, 2)
        self.swk = np.full(len(self.sw), -1, dtype=np.int64)

    # ---- arrays -> objects ---------------------------------------------------------------
    def pull(self) -> None:
        """Write the arrays' state back into the objects (before a command, at the end)."""
        loop = self.loop
        rig, L = loop.rig, self.L
        if not isinstance(loop.ctl, CompiledController):
            kc.unpack(self.c, self.lp, loop.ctl)
        _set(rig.mech, _MECH_STATE, self.m[kw.TH_M:kw.TAU_B + 1])
        _pull_rig(self.r, rig)
        _pull_subject(self.s, self.vis, rig.subject)
        self._pull_safety(loop.safety)
        _pull_plausibility(self.p, self.plp, loop.plausibility)
        _pull_task(self.ts, self.tbuf, loop.task)
        loop.k, loop.t, loop.I_c = int(L[kl.L_K]), float(L[kl.L_T]), float(L[kl.L_IC])
        loop.theta_imu = float(L[kl.L_THIMU])
        f = loop._fresh
        f[0], f[1], f[2], f[3] = (int(L[kl.L_TQ_NEW]), int(L[kl.L_IMU_NEW]),
                                  float(L[kl.L_TQ_AGE]), float(L[kl.L_IMU_AGE]))
        done = int(L[kl.L_SW])
        for (_, value), k in zip(loop._switch[:done], self.swk[:done], strict=True):
            loop.events.append((int(k), "I_c", value))
        del loop._switch[:done]
        self.sw, self.swk, L[kl.L_SW] = self.sw[done:], self.swk[done:], 0.0

    def _pull_safety(self, sa: sf.Safety) -> None:
        f = self.f
        sa.flags, sa.hold_zero = int(f[kl.FLAGS]), bool(f[kl.HOLD_ZERO])
        sa._e_buf[:] = self.ebuf.tolist()
        sa._e_i, sa._e_sum, sa._lp = int(f[kl.E_I]), float(f[kl.E_SUM]), float(f[kl.LP_S])
        sa._osc_ms, sa.peak_energy_J = float(f[kl.OSC_MS]), float(f[kl.PEAK_E])
        sa.peak_osc_Nm, sa._last_theta = float(f[kl.PEAK_OSC]), float(f[kl.LAST_THETA])
        sa._same_s = float(f[kl.SAME_S])
        code = int(f[kl.TRIP_CODE])
        if code and sa.tripped is None:
            names = _TRIP_VALUES.get(code, ())
            sa.tripped = sf.Trip(code, float(f[kl.TRIP_T]),
                                 {n: float(f[kl.TV0 + i]) for i, n in enumerate(names)})
            sa.tripped.detail = _trip_detail(code, f, self.loop.dt)

    def hold_zero(self) -> None:
        """A controlled end: torque 0 from the next tick on (:attr:`Safety.hold_zero`)."""
        self.f[kl.HOLD_ZERO] = 1.0


def _safety_arrays(sa: sf.Safety) -> tuple[np.ndarray, np.ndarray]:
    lim, tr = sa.lim, sa.tripped
    f = np.array([lim.torque_limit, lim.angle_min, lim.angle_max, lim.velocity_limit,
                  lim.energy_budget_J, lim.osc_rms_Nm, lim.stale_s, lim.stale_torque_Nm,
                  lim.hard_margin_rad, sa._a, sa._k_osc, lim.torque_max_age_s,
                  lim.imu_max_age_s, lim.imu_disagree_max, lim.torque_disagree_max,
                  lim.plausible_for_s, tr.code if tr else 0.0, tr.t if tr else 0.0,
                  0.0, 0.0, 0.0, 0.0, 0.0, sa.flags, sa.hold_zero, sa._e_i, sa._e_sum,
                  sa._lp, sa._osc_ms, sa.peak_energy_J, sa.peak_osc_Nm, sa._last_theta,
                  sa._same_s])
    return f, np.array(sa._e_buf)


def _trip_detail(code: int, f: np.ndarray, dt: float) -> str:
    """The words the plain loop gives these trips (device/trial.py, device/plausibility.py)."""
    which, a_enc = f[kl.TV2], f[kl.TV3]
    if code == sf.SENSOR_IMPLAUSIBLE and which == 1.0:
        return (f"IMU {f[kl.TV0] + a_enc:+.1f} rad/s² against the encoder's "
                f"{a_enc:+.1f} for {f[kl.TV4] * dt * 1e3:.0f} ms")
    if code == sf.SENSOR_IMPLAUSIBLE:
        return (f"torque sensor {f[kl.TV1]:+.2f} N·m off the drive model's prediction "
                f"for {f[kl.TV4] * dt * 1e3:.0f} ms")
    if code == sf.SENSOR_STALE:
        name = "torque sensor" if which == 1.0 else "IMU"
        return f"{name}: no new value for {a_enc * 1e3:.1f} ms"
    return ""


def _set(obj, names: tuple[str, ...], values: np.ndarray) -> None:
    for n, v in zip(names, values.tolist(), strict=True):
        setattr(obj, n, v)


def _mech_array(mech) -> np.ndarray:
    d, lg = mech.dr, mech.leg
    return np.array([d.k_t, d.b_t, d.k_b, d.b_b, d.k_arm, d.b_arm, d.b_m, d.J_m, d.J_p + d.I_arm,
                     d.I_arm, lg.I_h, lg.b_h, lg.k_h, lg.k_grav, mech.coupled, mech.substeps]
                    + [getattr(mech, n) for n in _MECH_STATE])


def _rig_array(rig) -> np.ndarray:
    d = rig.truth
    return np.array([rig.dt, rig.q, d.encoder_gain, rig.imu_every, d.imu_acc_bias,
                     d.imu_acc_noise, d.imu_gyro_noise, d.imu_gain, d.torque_gain, d.torque_noise,
                     sim_rig.SUBJECT_EVERY, rig._k, rig.acc_held, rig.gyro_held, rig.tau_cmd,
                     rig.enabled, rig.tau_mus, *rig._screen, rig._torque_t, rig._imu_t,
                     rig._tau_s_held, *rig.axes, not (rig.nobody or rig.still)])


def _pull_rig(r: np.ndarray, rig) -> None:
    rig._k = int(r[kw.K])
    rig.acc_held, rig.gyro_held = float(r[kw.ACC_HELD]), float(r[kw.GYRO_HELD])
    rig.tau_cmd, rig.tau_mus = float(r[kw.TAU_CMD]), float(r[kw.TAU_MUS])
    rig._screen = tuple(r[kw.SCR_E:kw.SCR_REF + 1].tolist())
    rig._torque_t, rig._imu_t = float(r[kw.TORQUE_T]), float(r[kw.IMU_T])
    rig._tau_s_held = float(r[kw.TAU_S_HELD])
    rig.axes = (float(r[kw.AX_TH]), float(r[kw.AX_OM]))


def _subject_arrays(subject) -> tuple[np.ndarray, np.ndarray]:
    p = subject.p
    s = np.array([getattr(p, n) for n in _SUBJECT_PARAMS] + [p.leg.b_h, p.leg.k_grav, p.leg.k_h]
                 + [subject.dt] + [getattr(subject, n) for n in _SUBJECT_STATE])
    return s, np.array(subject._vis, dtype=float).reshape(-1, 2)


def _pull_subject(s: np.ndarray, vis: np.ndarray, subject) -> None:
    values = s[kw.EFFORT:].tolist()
    for n, v in zip(_SUBJECT_STATE, values, strict=True):
        setattr(subject, n, v)
    subject.difficulty, subject.sprint = bool(subject.difficulty), bool(subject.sprint)
    subject.sprinting = bool(subject.sprinting)
    subject._vi, subject._tick = int(subject._vi), int(subject._tick)
    subject._vis = [tuple(x) for x in vis.tolist()]


def _plausibility_arrays(pl) -> tuple[np.ndarray, np.ndarray]:
    p = np.array([pl.dt, pl.J_d, pl.b_m, *pl._th, *pl._prev, *pl._over, pl.peak_imu,
                  pl.peak_torque, pl.imu_err, pl.torque_err])
    return p, np.array([kc.lowpass_array(lp) for lp in pl._lp])


def _pull_plausibility(p: np.ndarray, plp: np.ndarray, pl) -> None:
    pl._th = [float(p[kl.P_TH2]), float(p[kl.P_TH1])]
    pl._prev = (float(p[kl.P_PREV_S]), float(p[kl.P_PREV_C]))
    pl._over = [int(p[kl.P_OVER_IMU]), int(p[kl.P_OVER_TQ])]
    pl.peak_imu, pl.peak_torque = float(p[kl.P_PEAK_IMU]), float(p[kl.P_PEAK_TQ])
    pl.imu_err, pl.torque_err = float(p[kl.P_IMU_ERR]), float(p[kl.P_TQ_ERR])
    for lp, a in zip(pl._lp, plp, strict=True):
        kc.unpack_lowpass(a, lp)


def _task_arrays(task) -> tuple[np.ndarray, np.ndarray]:
    ts = np.array([task.dt, task.Omega_ref, task._n, task._i, task._sumsq, task._k, task.t,
                   task.Omega_h, task.x_ref, task.x_h, task.e_x,
                   math.nan if task.t_c is None else task.t_c, task._was_positive])
    return ts, np.array(task._buf, dtype=float)


def _pull_task(ts: np.ndarray, buf: np.ndarray, task) -> None:
    task._buf[:] = buf.tolist()
    task._i, task._k = int(ts[kl.T_I]), int(ts[kl.T_K])
    task._sumsq, task.t, task.Omega_h = float(ts[kl.T_SUMSQ]), float(ts[kl.T_T]), float(
        ts[kl.T_OMEGA])
    task.x_ref, task.x_h, task.e_x = (float(ts[kl.T_XREF]), float(ts[kl.T_XH]),
                                      float(ts[kl.T_EX]))
    tc = float(ts[kl.T_TC])
    task.t_c = None if math.isnan(tc) else tc
    task._was_positive = bool(ts[kl.T_WASPOS])


def warm_up(d: Design | None = None) -> None:
    """Run every compiled entry point once on a throwaway simulated trial (loads them from
    the disk cache, or compiles them the first time); ``d``: the controller design to use
    (without one, a placeholder: no design libraries are imported)."""
    from ..control.params import ControllerParams, DriveModel
    from ..device.safety import Safety, SafetyLimits
    from ..device.trial import TrialSpec
    from ..sim.subject import SubjectParams
    from ..sim.truth import PlantTruth

    if d is None:  # any numbers will do: only the types reach the compiled code
        one = ((1.0, 0.0, 0.0, 1.0, 0.0, 0.0),)
        d = Design(K=(0.0, 0.0, 0.0), A=(1.0, 1e-3, 1.0), Bu=(0.0, 0.0), M=(0.0, 0.0), sos=one,
                   J_d=1.0, b_m=0.0, closed_loop_poles_hz=(), check_sos=one)
    ctl = CompiledController(DriveModel(), ControllerParams(), d=d)
    rig = sim_rig.SimRig(PlantTruth(), SubjectParams.draw(0), 1e-3, 0)
    for coupled in (True, False):
        spec = TrialSpec(0.02, coupled, True, ((0.0, -0.1), (0.01, 0.0)), 2.0, 1.0)
        loop = TrialLoop(spec, rig, ctl, Safety(SafetyLimits(), 1e-3), 1e-3)
        fast = FastTrial(loop)
        fast.run(loop.n)
        fast.pull()
    ctl.step(None, 0.0, 0.0)
    ctl.correct(0.0)
    ctl.predict(0.0, 0.0)
    ctl.resync()
