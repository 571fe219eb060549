"""What a trial's ticks run on: the worker's one tick loop (:meth:`Worker.run_trial`) takes
one of these clocks as its parameter.

* :class:`RealTime`: one tick per period, waiting to each deadline (``clock.wait_until``),
  the real elapsed period given to the loop, each period and its compute time counted, too
  many late ones tripping ``DEADLINE``; every row to the ring at once, a slow reader losing
  the oldest and told so.
* :class:`Simulated`: one tick per call in simulated time (the real rig's Python tick, on
  the simulated rig), rows to the ring in blocks with back-pressure, optionally paced.
* :class:`Compiled`: the simulated rig's compiled run, a chunk of ticks per call.

The loop looks at the pipe, the watchdog and the status where :meth:`look_now` says: every
tick in real time, every ``LOOK_EVERY`` ticks in simulated time (the compiled chunks end there
too: the subject's difficulty report stops a chunk on such a tick).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol

import numpy as np

from . import clock
from . import safety as sf
from .fast_trial import FastTrial
from .faults import FaultInjection
from .trial import TrialLoop
from .trial_timing import TrialTiming

if TYPE_CHECKING:
    from ..sim.can_drive import SimulatedDrive

LOOK_EVERY = 50  # simulated time: ticks between looks at the pipe
COMPILED_CHUNK = 1000  # simulated time, compiled: ticks per run (~1 ms of wall time)
BLOCK = 250  # simulated time: rows per block to the ring
RING_FULL = "sample ring full for 5 s: session side not reading"


def _put(clk, rows) -> None:
    """Rows to the clock's sink with back-pressure; a reader that takes none for 5 s is the
    clock's stop reason."""
    if not clk.ring.put_many(rows):
        clk.stop_reason = RING_FULL


class RowSink(Protocol):
    """Where a clock's sample rows go: the worker's :class:`~.ring.SampleRing` (or the
    in-process device's list)."""

    def put(self, row: np.ndarray) -> object:
        """One row now; a slow reader loses the oldest (real time)."""

    def put_many(self, rows) -> bool:
        """Rows with back-pressure; False: the reader did not take them in time."""


@dataclass
class RealTime:
    """One tick per period of the real-time clock (see the module docstring)."""

    ring: RowSink
    dt: float
    spin_s: float
    max_period_s: float
    max_late_per_1000: int
    inject: FaultInjection = field(default_factory=FaultInjection)
    #: can_sim: the simulated drive, whose work runs in this thread (on a real rig: on the
    #: drive's processor), taken out of the host's compute
    drive: SimulatedDrive | None = None
    timing: TrialTiming = field(default_factory=TrialTiming)
    periods: list = field(default_factory=list)
    stop_reason: str = ""

    def __post_init__(self) -> None:
        self._prev = time.perf_counter()
        self._deadline = self._prev + self.dt
        #: perf_counter when the trial's clock started: tick k runs at this plus the sum of
        #: the periods up to k (each row's ``period``)
        self.started_at = self._prev

    def advance(self, loop: TrialLoop) -> None:
        clock.wait_until(self._deadline, self.spin_s)
        now = time.perf_counter()
        period, self._prev = now - self._prev, now
        self._deadline, skipped = clock.next_deadline(self._deadline, now, self.dt)
        self.timing.skipped += skipped
        busy = self.drive.busy_s if self.drive is not None else 0.0
        row = loop.tick(period)
        self.timing.compute.append(time.perf_counter() - now)
        if self.drive is not None:  # the host's share: less the simulated drive's work
            self.timing.host.append(self.timing.compute[-1] - self.drive.busy_s + busy)
        inj = self.inject
        if inj.stall_at_s is not None and abs(loop.t - inj.stall_at_s) < 0.0005:
            time.sleep(inj.stall_ms / 1000.0)  # injected: the process is late this tick
        self.ring.put(row)
        self.periods.append(period)
        late = self.timing.note(period, self.dt)
        if period > self.max_period_s or late > self.max_late_per_1000:
            loop.safety.trip(sf.DEADLINE, loop.t, period_s=period, late_in_1000=late)

    def look_now(self, loop: TrialLoop) -> bool:
        return True

    def finish(self, loop: TrialLoop) -> None:
        """Stopped early: one more tick commands (and records) zero."""
        loop.safety.hold_zero = True
        self.ring.put_many([loop.tick(self.dt)])


@dataclass
class Simulated:
    """One tick per call in simulated time, the real rig's Python tick (see the module
    docstring); ``pace``: at most this many times real time (0: as fast as it goes)."""

    ring: RowSink
    dt: float
    pace: float = 0.0
    timing: TrialTiming = field(default_factory=TrialTiming)
    periods: list = field(default_factory=list)
    stop_reason: str = ""
    pending: list = field(default_factory=list)

    def __post_init__(self) -> None:
        self._start = time.perf_counter()

    def advance(self, loop: TrialLoop) -> None:
        self.pending.append(loop.tick(self.dt))
        self.periods.append(self.dt)
        if self.pace and loop.k % 20 == 0:
            clock.pace(self._start, loop.k * self.dt, self.pace)
        if len(self.pending) >= BLOCK or loop.done:
            self.flush()

    def flush(self) -> None:
        if self.pending:
            _put(self, self.pending)
        self.pending = []

    def look_now(self, loop: TrialLoop) -> bool:
        return loop.k % LOOK_EVERY == 0

    def finish(self, loop: TrialLoop) -> None:
        loop.safety.hold_zero = True
        self.pending.append(loop.tick(self.dt))
        self.flush()


@dataclass
class Compiled:
    """The simulated rig's compiled run, a chunk of ticks per call (see the module
    docstring); ``calibrating``: a chunk stops where the subject's report would be seen."""

    ring: RowSink
    dt: float
    fast: FastTrial
    calibrating: bool = False
    pace: float = 0.0
    timing: TrialTiming = field(default_factory=TrialTiming)
    periods: list = field(default_factory=list)  # none measured: every period is dt
    stop_reason: str = ""

    def __post_init__(self) -> None:
        self._start = time.perf_counter()
        # paced: chunks of 20 ms of wall time, so a command is seen within one
        self._chunk = max(1, round(0.02 * self.pace / self.dt)) if self.pace else COMPILED_CHUNK

    def advance(self, loop: TrialLoop) -> None:
        rows = self.fast.run(min(loop.n, self.fast.k + self._chunk),
                             stop_every=LOOK_EVERY if self.calibrating else 0)
        if self.pace:
            clock.pace(self._start, self.fast.k * self.dt, self.pace)
        _put(self, rows)

    def look_now(self, loop: TrialLoop) -> bool:
        return True

    def finish(self, loop: TrialLoop) -> None:
        loop.safety.hold_zero = True  # the same state the compiled run reads
        _put(self, self.fast.run(self.fast.k + 1))


TickClock = RealTime | Simulated | Compiled
