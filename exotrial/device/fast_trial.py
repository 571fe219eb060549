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

from ..channels import CHANNELS
from ..control.controller import Controller
from ..control.design import Design
from ..kernel import loop as kl
from ..kernel import world as kw
from ..sim import rig as sim_rig
from .trial import TrialLoop

_SUBJECT_PARAMS = ("a_max", "a_brake", "v_max", "w", "Omega_comfort", "K_e", "K_p", "K_i",
                   "noise", "brake_threshold", "A_comfort", "prop_tau_s", "K_cc", "B_cc",
                   "cc_share", "cc_s", "learn_s", "tau_c", "lead_share")
_SUBJECT_STATE = ("effort", "integ", "tau", "noise_state", "prop_ms", "p_brake_all",
                  "p_total_all", "hard_time", "difficulty", "_vi", "Omega_ref_seen", "t",
                  "_tick", "cocontraction", "sprint", "I_hat", "b_hat", "omega_prev",
                  "total_prev", "sprinting")
_MECH_STATE = ("th_m", "om_m", "th", "om", "th_h", "om_h", "acc", "acc_h", "tau_s", "tau_b")
#: noise values one tick may draw at most: the rig's (torque + IMU + gyro), the subject's (1)
_DRAWS_PER_TICK = 3


def eligible(loop: TrialLoop) -> bool:
    """The compiled loop covers this trial: the plain simulated rig, nothing injected."""
    rig = loop.rig
    return (type(rig) is sim_rig.SimRig and loop.spec.excitation is None
            and math.isinf(rig.drop_torque_at) and math.isinf(rig.drop_imu_at)
            and not rig.drift and not rig.mech.port_imposed and not rig.waiting
            and isinstance(loop.ctl, Controller))


class FastTrial:
    """One trial's state as arrays, and the compiled run of its ticks."""

    def __init__(self, loop: TrialLoop):
        assert isinstance(loop.rig, sim_rig.SimRig), "the compiled loop runs the simulated rig"
        self.loop, self.rig = loop, loop.rig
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
        rng, srng = self.rig.rng, self.rig.subject.rng
        g_buf, g_i = rng.block(_DRAWS_PER_TICK * n + 3)
        gs_buf, gs_i = srng.block(n // sim_rig.SUBJECT_EVERY + 2)
        kl.run(until, stop_every, self.L, self.sw, self.swk, self.c, self.adm, self.lp, self.m,
               self.r, self.s, self.vis, g_buf, g_i, gs_buf, gs_i, self.f, self.ebuf, self.p,
               self.plp, self.ts, self.tbuf, self.sensed, self.out)
        rng.consumed(g_i)
        srng.consumed(gs_i)
        return self.out[k0:self.k]

    # ---- objects -> arrays ---------------------------------------------------------------
    def push(self) -> None:
        """Copy every object's state into the arrays (at attach, after a command)."""
        loop, rig = self.loop, self.rig
        ctl = loop.ctl  # its own state: shared, not copied
        self.c, self.adm, self.lp = ctl.c, ctl.adm.a, ctl.lp.a
        self.m = _mech_array(rig.mech)
        self.r = _rig_array(rig)
        self.s, self.vis = _subject_arrays(rig.subject)
        # the safety's and the plausibility's own state: shared, not copied (one source)
        self.f, self.ebuf = loop.safety.f, loop.safety.ebuf
        self.p, self.plp = loop.plausibility.p, loop.plausibility.plp
        self.ts, self.tbuf = loop.task.ts, loop.task.buf
        self.L = np.array([loop.dt, loop.n, loop.k, loop.t, loop.I_c, loop.theta_imu,
                           loop.spec.coupled, loop.spec.tau_offset, loop.spec.imu_bias,
                           *loop._fresh, 0.0])
        self.sw = np.array(loop._switch, dtype=float).reshape(-1, 2)
        self.swk = np.full(len(self.sw), -1, dtype=np.int64)

    # ---- arrays -> objects ---------------------------------------------------------------
    def pull(self) -> None:
        """Write the arrays' state back into the objects (before a command, at the end)."""
        loop, rig, L = self.loop, self.rig, self.L
        _set(rig.mech, _MECH_STATE, self.m[kw.TH_M:kw.TAU_B + 1])
        _pull_rig(self.r, rig)
        _pull_subject(self.s, self.vis, rig.subject)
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


def warm_up(d: Design | None = None) -> None:
    """Run every compiled entry point once on a throwaway simulated trial (loads them from
    the disk cache, or compiles them the first time); ``d``: the controller design to use
    (without one, a placeholder: no design libraries are imported)."""
    from ..control.params import ControllerParams, DriveModel
    from ..sim import population
    from ..sim.truth import PlantTruth
    from ..trips import OPERATOR
    from .safety import Safety, SafetyLimits
    from .trial import TrialSpec

    if d is None:  # any numbers will do: only the types reach the compiled code
        one = ((1.0, 0.0, 0.0, 1.0, 0.0, 0.0),)
        d = Design(K=(0.0, 0.0, 0.0), A=(1.0, 1e-3, 1.0), Bu=(0.0, 0.0), M=(0.0, 0.0), sos=one,
                   J_d=1.0, b_m=0.0, closed_loop_poles_hz=(), check_sos=one)
    ctl = Controller(DriveModel(), ControllerParams(), d=d)
    rig = sim_rig.SimRig(PlantTruth(), population.draw(0), 1e-3, 0)
    for coupled in (True, False):
        spec = TrialSpec(0.02, coupled, True, ((0.0, -0.1), (0.01, 0.0)), 2.0, 1.0)
        loop = TrialLoop(spec, rig, ctl, Safety(SafetyLimits(), 1e-3), 1e-3)
        fast = FastTrial(loop)
        fast.run(loop.n)
        fast.pull()
        # the real rig's path: the same compiled checks, called from Python each tick
        plain = TrialLoop(spec, rig, ctl, Safety(SafetyLimits(), 1e-3), 1e-3)
        plain.tick()
        plain.safety.trip(OPERATOR, plain.t)
    ctl.step(None, 0.0, 0.0)
    ctl.correct(0.0)
    ctl.predict(0.0, 0.0)
    ctl.resync()


def warm(d: Design | None = None) -> float:
    """Load (or, the first time, compile) every kernel by running each once on a throwaway
    trial; returns the seconds it took. Called when a worker starts, before it says ready.
    ``d``: a controller design to use (without one, a placeholder)."""
    import time

    t0 = time.perf_counter()
    warm_up(d)
    return time.perf_counter() - t0
