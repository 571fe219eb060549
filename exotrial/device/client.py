"""The session side of the device worker: start it, command it, read its samples and events.

:class:`DeviceClient` starts the worker process (:func:`exotrial.device.worker.worker_main`),
sends commands over a pipe, reads samples from the shared-memory ring, and drains the worker's
events all the time on a thread of its own (between trials the worker streams idle status, and
a full pipe must never block the loop). A silent worker is reported after 80 ms and given up
after 3 s.
"""

from __future__ import annotations

import contextlib
import queue
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import asdict, replace

import numpy as np

from . import messages as msg_
from .messages import ARGUMENT, Command, Event, Message
from .ring import SampleRing
from .start import start_early, worker_context
from .trial import CHANNELS, TrialSpec
from .unreachable import RigUnreachable
from .worker import CLIENT_TIMEOUT_S, DEAD_AFTER_S, WorkerConfig, worker_main


class WorkerDied(RuntimeError):  # noqa: N818 (reads as the event it is)
    """The worker process died or went silent; the session side stops and says so."""


class TrialRefused(RuntimeError):  # noqa: N818 (reads as the event it is)
    """The worker would not start the trial (a latched fault); nothing ran, nothing moved."""


class DeviceClient:
    """Session side of the worker: start it, command it, read its samples and events."""

    def __init__(self, cfg: WorkerConfig):
        start_early()  # the forkserver loads while the controller is designed
        ctx = worker_context()
        if cfg.design is None:  # designed here, on the session side: the worker never imports
            from ..control.design import design  # the design libraries (~1 s of its start)

            cfg = replace(cfg, design=design(cfg.drive, cfg.controller))
        self.cfg = cfg
        self.ring = SampleRing(len(CHANNELS))
        self.conn, child = ctx.Pipe()
        # multiprocessing's contexts are typed as BaseContext, which names no Process
        self.proc = ctx.Process(  # type: ignore[attr-defined]
            target=worker_main, args=(cfg, child, self.ring.name), daemon=True,
            name="exotrial-worker")
        self.proc.start()
        child.close()
        self.events: deque = deque()
        self.poll_s = 0.0005  # how long a read waits for events; a GUI may wait longer
        self._lock = threading.Lock()
        self._alive = True
        #: between trials: the newest idle status, and a callback for it and for idle faults
        self.idle_status: dict = {}
        self.on_idle: Callable[[Message], None] | None = None
        self._inbox: queue.Queue = queue.Queue()
        self._closed = ""
        self._reader = threading.Thread(target=self._read, daemon=True, name="exotrial-events")
        self._reader.start()
        self._hb = threading.Thread(target=self._heartbeat, daemon=True)
        try:
            ready = self.wait_for(Event.READY, timeout=60)
        except (WorkerDied, RigUnreachable):
            self._alive = False
            self.proc.join(timeout=1)
            self.ring.close()
            raise
        assert isinstance(ready, msg_.Ready)
        self.policy = ready.policy
        #: the rig as it came up (drive identity, bus load ...), as the session records it
        self.ready_info = ready.payload()
        self._hb.start()

    def _heartbeat(self) -> None:
        while self._alive:
            try:
                self.send(Command.HEARTBEAT)
            except WorkerDied:
                return  # the session side finds out on its next read
            time.sleep(0.1)

    def send(self, cmd: Command, arg=None) -> None:
        """One command and its argument (``messages.ARGUMENT`` says which type each takes)."""
        cmd = Command(cmd)  # an unknown command is a ValueError here, not silence there
        if not isinstance(arg, ARGUMENT[cmd]):
            raise TypeError(f"command {cmd!s} takes {ARGUMENT[cmd]}, not {arg!r}")
        with self._lock:
            try:
                self.conn.send((cmd, arg))
            except (BrokenPipeError, OSError) as e:
                raise WorkerDied(f"device worker is gone ({e})") from e

    def _read(self) -> None:
        """Drain the worker's pipe all the time, so the worker never blocks on a full pipe
        (it streams idle status between trials, when nobody else reads); each event is
        decoded into its dataclass here."""
        while True:
            try:
                msg = msg_.decode(*self.conn.recv())
            except (EOFError, OSError) as e:
                self._closed = str(e) or type(e).__name__
                self._inbox.put(msg_.Closed(reason=self._closed))
                return
            if isinstance(msg, msg_.Idle):
                self.idle_status = msg.extra
            between_trials = isinstance(msg, msg_.Idle) or (isinstance(msg, msg_.Fault)
                                                            and msg.idle)
            callback = self.on_idle
            if between_trials and callback is not None:
                callback(msg)
            elif not isinstance(msg, msg_.Idle | msg_.Heartbeat):
                self._inbox.put(msg)

    def poll_events(self, timeout: float = 0.0) -> list[Message]:
        out = []
        try:
            out.append(self._inbox.get(timeout=timeout) if timeout > 0
                       else self._inbox.get_nowait())
            while True:
                out.append(self._inbox.get_nowait())
        except queue.Empty:
            pass
        if out:  # what the worker said before it went (e.g. why it could not start) comes first
            return out
        if self._closed:
            raise WorkerDied(f"device worker closed its pipe ({self._closed})")
        if not self.proc.is_alive():
            raise WorkerDied(f"device worker exited (code {self.proc.exitcode})")
        return out

    def wait_for(self, what: Event, timeout: float) -> Message:
        """The next event ``what`` (the others are kept in :attr:`events`)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for msg in self.poll_events(0.05):
                if msg.event == what:
                    return msg
                if isinstance(msg, msg_.Failed):  # the worker could not bring the rig up
                    raise RigUnreachable(msg.reason)
                self.events.append(msg)
        raise WorkerDied(f"device worker did not answer '{what}' within {timeout} s")

    def run_trial(self, spec: TrialSpec, on_samples=None,
                  on_event: Callable[[Message], None] | None = None,
                  calibrating: bool = False) -> tuple[np.ndarray, msg_.TrialEnded]:
        """Run one trial; stream samples to ``on_samples`` and events to ``on_event``; return
        (all samples, how it ended)."""
        if calibrating:
            self.send(Command.CALIBRATING, True)
        self.send(Command.START_TRIAL, asdict(spec))
        chunks: list[np.ndarray] = []
        missed, warned = 0, False
        last_heard = time.monotonic()
        while True:
            had = len(chunks)
            missed += self._take(chunks, on_samples)
            if len(chunks) > had:
                last_heard = time.monotonic()
            for msg in self.poll_events(self.poll_s):
                last_heard, warned = time.monotonic(), False
                if on_event:
                    on_event(msg)
                if isinstance(msg, msg_.Refused):
                    raise TrialRefused(msg.reason)
                if isinstance(msg, msg_.TrialEnded):
                    missed += self._take(chunks, on_samples)
                    data = np.concatenate(chunks) if chunks else np.empty((0, len(CHANNELS)))
                    return data, replace(msg, missed_samples=missed)
            silent = time.monotonic() - last_heard
            if silent > CLIENT_TIMEOUT_S and on_event and not warned:
                warned = True
                on_event(msg_.WorkerSilent(silent_s=silent))
            if silent > DEAD_AFTER_S:
                raise WorkerDied(f"device worker silent for {silent:.1f} s mid-trial")

    def _take(self, chunks: list[np.ndarray], on_samples) -> int:
        """The ring's new rows into ``chunks`` (and to ``on_samples``); the rows it lost."""
        rows, missed = self.ring.take()
        if len(rows):
            chunks.append(rows)
            if on_samples:
                on_samples(rows)
        return missed

    def host_loss(self) -> dict:
        """Commissioning: the drive's reaction to a lost host, measured by the worker."""
        self.send(Command.HOST_LOSS)
        return self.wait_for(Event.HOST_LOSS, timeout=10).payload()

    def host_probe(self, seconds: float) -> dict:
        """Commissioning: ``seconds`` of the platform's 1 kHz timing, measured by the worker."""
        self.send(Command.HOST_PROBE, seconds)
        return self.wait_for(Event.HOST_PROBE, timeout=seconds + 30).payload()

    def close(self) -> None:
        self._alive = False
        with contextlib.suppress(WorkerDied):
            self.send(Command.SHUTDOWN)
        self.proc.join(timeout=5)
        if self.proc.is_alive():
            self.proc.kill()
        self.ring.close()
