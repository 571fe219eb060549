"""A trial on the simulated rig run by the compiled loop, over the objects' own arrays.

Every object of a :class:`~exotrial.device.trial.TrialLoop` (the trial, the controller, the
safety, the plausibility, the task, the simulated rig, its mechanics and its subject) keeps its
state in arrays that its compiled functions advance; :class:`FastTrial` hands those same arrays
to :func:`exotrial.sim.loop.run` as named bundles (:class:`~exotrial.sim.loop.SimTrial`),
so nothing is copied in or out: between two runs the
objects are what the plain loop would have left, and a command the worker handles between
them (an I_c set, a stop) is seen by the next.
"""

from __future__ import annotations

import numpy as np

from ..channels import CHANNELS
from ..control.controller import Controller
from ..control.design import Design
from ..jit.cache import mark_compiled
from ..kernel.state import new_io
from ..sim import loop as sim_loop
from ..sim import rig as sim_rig
from ..sim.subject import Subj
from .trial import TrialLoop, TrialSpec


def eligible(loop: TrialLoop) -> bool:
    """The compiled loop covers this trial: the simulated rig itself (a wrapper that injects
    faults in Python, or a CAN path, runs the plain loop), not waiting between trials."""
    rig = loop.rig
    return (type(rig) is sim_rig.SimRig and not rig.waiting
            and isinstance(loop.ctl, Controller))


class FastTrial:
    """The compiled run of one trial's ticks, over its objects' arrays."""

    def __init__(self, loop: TrialLoop):
        assert isinstance(loop.rig, sim_rig.SimRig), "the compiled loop runs the simulated rig"
        self.loop, self.rig = loop, loop.rig
        self.out = np.zeros((loop.n, len(CHANNELS)))
        self.io = new_io()

    @classmethod
    def attach(cls, loop: TrialLoop) -> FastTrial | None:
        """The compiled run of ``loop``, or None where only the plain loop will do."""
        return cls(loop) if eligible(loop) else None

    @property
    def k(self) -> int:
        return self.loop.k

    @property
    def tripped(self) -> bool:
        return self.loop.safety.tripped is not None

    @property
    def difficulty(self) -> bool:
        """The simulated subject's report of difficulty reversing the leg."""
        return self.rig.subject.s[Subj.difficulty] != 0.0

    def run(self, until: int, stop_every: int = 0) -> np.ndarray:
        """Tick up to tick ``until`` (exclusive) or a trip; the sample rows made. With
        ``stop_every``, stop at the first multiple of it once the subject reported difficulty
        (see :func:`~exotrial.sim.loop.run`)."""
        loop, rig = self.loop, self.rig
        subject = rig.subject
        k0, until = self.k, min(until, loop.n)  # never past the trial's rows
        n = max(0, until - k0)
        g_buf, g_i = rig.rng.block(sim_rig.DRAWS_PER_TICK * n + 3)
        gs_buf, gs_i = subject.rng.block(n // sim_rig.SUBJECT_EVERY + 2)
        sim = sim_loop.SimTrial(
            trial=loop.arrays, control=loop.ctl.arrays, guard=loop.safety.arrays,
            check=loop.plausibility.arrays, task=loop.task.arrays, io=self.io,
            world=sim_loop.World(rig=rig.r, mech=rig.mech.m, subject=subject.s, vis=subject.vis),
            noise=sim_loop.Noise(sensors=g_buf, sensors_i=g_i, subject=gs_buf, subject_i=gs_i))
        sim_loop.run(until, stop_every, sim, self.out)
        rig.rng.consumed(g_i)
        subject.rng.consumed(gs_i)
        loop.note_switches()
        return self.out[k0:self.k]


def _throwaway(d: Design | None) -> tuple[Controller, sim_rig.SimRig, list[TrialSpec]]:
    """A controller, a simulated rig and a coupled and an uncoupled trial's spec to warm the
    kernels on; ``d``: the controller design to use (without one, a placeholder: no design
    libraries are imported, and only the types reach the compiled code)."""
    from ..control.params import ControllerParams, DriveModel
    from ..sim import population
    from ..sim.truth import PlantTruth

    if d is None:  # any numbers will do: only the types reach the compiled code
        one = ((1.0, 0.0, 0.0, 1.0, 0.0, 0.0),)
        d = Design(K=(0.0, 0.0, 0.0), A=(1.0, 1e-3, 1.0), Bu=(0.0, 0.0), M=(0.0, 0.0), sos=one,
                   J_d=1.0, b_m=0.0, closed_loop_poles_hz=(), check_sos=one)
    ctl = Controller(DriveModel(), ControllerParams(), d=d)
    rig = sim_rig.SimRig(PlantTruth(), population.draw(0), 1e-3, 0)
    specs = [TrialSpec(0.02, coupled, True, ((0.0, -0.1), (0.01, 0.0)), 2.0, 1.0)
             for coupled in (True, False)]
    return ctl, rig, specs


def warm_compiled_loop(d: Design | None = None) -> None:
    """Run the simulated rig's compiled loop (:func:`exotrial.sim.loop.run`) once on a
    throwaway trial of each kind: loads it from the disk cache, or compiles it."""
    from .safety import Safety, SafetyLimits

    ctl, rig, specs = _throwaway(d)
    for spec in specs:
        loop = TrialLoop(spec, rig, ctl, Safety(SafetyLimits(), 1e-3), 1e-3)
        FastTrial(loop).run(loop.n)


def warm_python_tick(d: Design | None = None) -> None:
    """Run the real rig's path once (a Python tick calling the same compiled checks and
    steps), a trip, and the controller's own entry points: loads or compiles them."""
    from ..trips import OPERATOR
    from .safety import Safety, SafetyLimits

    ctl, rig, specs = _throwaway(d)
    for spec in specs:
        plain = TrialLoop(spec, rig, ctl, Safety(SafetyLimits(), 1e-3), 1e-3)
        plain.tick()
        plain.safety.trip(OPERATOR, plain.t)
    ctl.step(None, 0.0, 0.0)
    ctl.correct(0.0)
    ctl.predict(0.0, 0.0)
    ctl.resync()


def warm_up(d: Design | None = None) -> None:
    """Run every compiled entry point once on throwaway trials (loads them from the disk
    cache, or compiles them the first time): the compiled loop first, since the second
    process :func:`warm` starts compiles the real rig's path meanwhile."""
    warm_compiled_loop(d)
    warm_python_tick(d)


def warm(d: Design | None = None) -> float:
    """Load (or, the first time, compile) every kernel by running each once on a throwaway
    trial; returns the seconds it took. Called when a worker starts, before it says ready.
    ``d``: a controller design to use (without one, a placeholder). A first compile is split
    over two processes where there are two cores (:mod:`.compile_ahead`)."""
    import time

    from . import compile_ahead

    t0 = time.perf_counter()
    ahead = compile_ahead.start()
    try:
        warm_up(d)
    finally:
        compile_ahead.finish(ahead)
    mark_compiled()  # every kernel ran once: compiled (or loaded) whole
    return time.perf_counter() - t0


if __name__ == "__main__":  # the first compile's helper process (compile_ahead.COMMAND)
    warm_python_tick()
