"""A simulated rig in the session's own process: the device a study planner's sessions use.

In simulated time on the simulated rig nothing waits on a clock and no hardware is there to
protect, so a session needs no device worker process: :class:`InProcessDevice` runs the same
objects the worker would (the controller, the safety, the simulated rig and its subject, each
trial's :class:`~exotrial.device.trial.TrialLoop`) and the same compiled loop
(:class:`~exotrial.device.fast_trial.FastTrial`) in the caller's thread, and answers with the
worker's own :class:`~exotrial.device.messages.TrialEnded` payload. A session on it gives the
trials ``exotrial-run`` gives for the same seed (tests/test_design.py holds them equal).

It offers the part of :class:`~exotrial.device.client.DeviceClient` a headless session uses
(``run_trial``, ``send``, ``wait_for``, ``close``); anything else (a real rig, real time, the
faults tests inject) is the worker's, and :func:`in_process_device` refuses it.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

import numpy as np

from ..control.controller import Controller
from ..sim import population
from ..sim.truth import PlantTruth
from . import messages as msg_
from . import safety as sf
from . import trial_clock as tc
from .backend import open_backend
from .client import TrialRefused
from .fast_trial import FastTrial, warm
from .messages import Command, Event, Message
from .safety import Safety
from .trial import CHANNELS, TrialLoop, TrialSpec
from .trial_timing import TrialTiming
from .worker import WorkerConfig, trial_ended

_WARMED: list[float] = []  # this process's kernels, loaded once (a planner's worker: hundreds)


def _warm_once(d) -> float:
    """Load every kernel once per process (fast_trial.warm); the seconds the first load took."""
    if not _WARMED:
        _WARMED.append(warm(d))
    return _WARMED[0]


class InProcessRefused(ValueError):  # noqa: N818 (reads as the event it is)
    """A configuration only the device worker process can run (a real rig, real time, an
    injected fault)."""


def in_process_device(cfg: WorkerConfig) -> InProcessDevice:
    """The in-process device for ``cfg``; InProcessRefused says why a config needs the worker."""
    if cfg.backend != "sim" or cfg.clock != "fast" or cfg.nobody or not cfg.compiled:
        raise InProcessRefused(f"in process: only the simulated rig (backend sim) in simulated "
                               f"time with a subject, not backend {cfg.backend!r} clock "
                               f"{cfg.clock!r}{' nobody' if cfg.nobody else ''}")
    if cfg.inject != type(cfg.inject)():
        raise InProcessRefused("in process: injected faults are the device worker's")
    if cfg.pace:
        raise InProcessRefused("in process: a paced dry run is the device worker's")
    return InProcessDevice(cfg)


class InProcessDevice:
    """The simulated rig and its loop in this process (see the module docstring)."""

    policy = "in process (simulated time)"

    def __init__(self, cfg: WorkerConfig):
        if cfg.design is None:
            from ..control.design import design

            cfg.design = design(cfg.drive, cfg.controller)
        self.cfg, self.dt = cfg, cfg.controller.dt
        self.warm_s = _warm_once(cfg.design)
        self.ctl = Controller(cfg.drive, cfg.controller, cfg.limits.torque_limit, cfg.design)
        truth = cfg.truth or PlantTruth.from_model(cfg.drive)
        self.rig = open_backend("sim", truth, population.draw(cfg.seed, cfg.spread),
                                cfg.controller, cfg.seed, imu_rate_hz=cfg.drive.imu_rate_hz).rig
        self.safety = Safety(cfg.limits, self.dt)
        #: no wall clock paces the trials: the timing a trial reports is the nominal period's
        self._timing = TrialTiming().stats([], self.dt)
        self.latched: sf.Trip | None = None
        self.ready_info: dict = {"policy": self.policy, "kernel_warm_s": self.warm_s,
                                 "bus_load": {}, "error_history": None, "heartbeat": {},
                                 "commissioning_refusal": "", **self.rig.came_up()}
        self.poll_s = 0.0
        self.on_idle: Callable[[Message], None] | None = None
        self.idle_status: dict = {}
        self._calibrating = False
        self._abort = threading.Event()  # Abort or Stop from another thread: the next chunk
        self._stop = threading.Event()
        self._answers: dict[str, Message] = {}

    def send(self, cmd: Command, arg=None) -> None:
        """A command, handled as the worker handles it between or during trials."""
        cmd = Command(cmd)
        if cmd == Command.CALIBRATING:
            self._calibrating = bool(arg)
        elif cmd == Command.ABORT:
            self._abort.set()
        elif cmd == Command.OPERATOR_STOP:
            self._stop.set()
            self.rig.disable()
            self.latched = sf.Trip(sf.OPERATOR, 0.0)
        elif cmd == Command.RESET:
            self.rig.reset_fault()
            self.latched = None
            self._stop.clear()
            self.safety.reset()
            self.ctl.reset(0.0)
            self._answers[Event.RESET_DONE] = msg_.ResetDone(fault=self.rig.fault or "")

    def wait_for(self, what: Event, timeout: float) -> Message:
        """The answer to the last command that has one (Reset)."""
        if what not in self._answers:
            raise RuntimeError(f"in process: nothing answers {what!r}")
        return self._answers.pop(what)

    def run_trial(self, spec: TrialSpec, on_samples=None, on_event=None,
                  calibrating: bool = False) -> tuple[np.ndarray, msg_.TrialEnded]:
        """One trial in compiled chunks; (its sample rows, the worker's TrialEnded)."""
        if self.latched is not None:
            raise TrialRefused(f"latched fault: {self.latched}; reset first")
        self._calibrating = self._calibrating or calibrating
        self._abort.clear()
        self.safety.reset()
        loop = TrialLoop(spec, self.rig, self.ctl, self.safety, self.dt)
        fast = FastTrial.attach(loop)
        assert fast is not None, "the simulated rig runs the compiled loop"
        rows = _Rows(on_samples)
        stop_reason, difficulty = self._ticks(loop, tc.Compiled(
            rows, self.dt, fast, calibrating=self._calibrating))
        self.rig.disable()
        data = np.concatenate(rows.chunks) if rows.chunks else np.empty((0, len(CHANNELS)))
        ended = trial_ended(loop, self.rig, self._timing, stop_reason, difficulty)
        trip = loop.safety.tripped
        if trip is not None and trip.code != sf.OPERATOR:
            self.latched = trip
        self._calibrating = False
        return data, ended

    def _ticks(self, loop: TrialLoop, clk: tc.Compiled) -> tuple[str, bool]:
        """The trial's ticks on the worker's compiled clock: between chunks an abort or a
        stop is seen, and while calibrating the subject's report of difficulty stops the run
        at the tick the worker's would; an early stop ends with a tick at zero torque."""
        stop_reason, difficulty = "", False
        while not loop.done:
            clk.advance(loop)
            if clk.fast.tripped:
                break
            if self._calibrating and clk.fast.difficulty:
                difficulty = True
            if self._abort.is_set():
                stop_reason = "aborted by the operator"
            if difficulty or stop_reason or self._stop.is_set():
                break
        if self._stop.is_set() and not clk.fast.tripped:
            loop.safety.trip(sf.OPERATOR, loop.t)
        if not loop.done:
            clk.finish(loop)
        return stop_reason, difficulty

    def close(self) -> None:
        self.rig.disable()


class _Rows:
    """Where the in-process clock's rows go (the worker's ring, here a list), each chunk
    also handed to ``on_samples``."""

    def __init__(self, on_samples):
        self.chunks: list[np.ndarray] = []
        self.on_samples = on_samples

    def put(self, row: np.ndarray) -> None:
        self.put_many([row])

    def put_many(self, rows) -> bool:
        rows = np.asarray(rows)
        self.chunks.append(rows)
        if self.on_samples is not None:
            self.on_samples(rows)
        return True
