"""Qt bridge: session-runner events (from its threads) to a Qt signal; samples to a buffer.

The runner knows nothing of Qt; it calls listeners and sample taps from its own threads (the
trial thread, the device client's event thread). This bridge never emits a Qt signal from
those threads: it puts each event on a plain thread-safe queue, and a timer in the GUI thread
drains it every 10 ms and emits ``event`` there (events of the GUI thread's own actions are
emitted at once). (Emitting from a Python thread to slots in the
GUI thread was the suite's intermittent segfault in pytest-qt's event processing: PySide6 >= 6.8,
PYSIDE-3124.) It keeps the latest samples in a bounded buffer the GUI drains at its frame rate:
the GUI never blocks the runner or the worker.
"""

from __future__ import annotations

import logging
import queue
import threading
import time

import numpy as np
from PySide6.QtCore import QObject, QTimer, Signal

from ..device.trial import CHANNELS
from ..session.events import RunnerEvent
from ..session.runner import SessionRunner
from .gui_gc import collect_in_gui_thread


class RunnerBridge(QObject):
    #: a runner event (what, info), in the GUI thread (not ``event``: QObject.event is Qt's
    #: virtual event handler, which a signal of that name would shadow)
    happened = Signal(str, dict)

    def __init__(self, runner: SessionRunner, keep_s: float = 10.0, dt: float = 1e-3,
                 width: int = len(CHANNELS)):
        super().__init__()
        self.runner = runner
        runner.poll_s = 0.004  # read samples every 4 ms: plenty for 60 fps, fewer GIL hand-offs
        self._buf = np.zeros((int(keep_s / dt), width))
        self._n = 0  # rows held (<= capacity), newest at _n - 1 after a roll
        self.new_rows = 0
        self.last_arrival = 0.0  # perf_counter when the newest rows arrived
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._events: queue.SimpleQueue = queue.SimpleQueue()  # filled from other threads
        self._gui_thread = threading.current_thread()
        runner.listeners.append(self._on_event)
        runner.live.append(self._on_rows)
        runner.log.source = "operator window"
        runner.log.logger.addHandler(_LogToWindow(self))
        self._pump = QTimer(self)
        self._pump.timeout.connect(self.pump)
        self._pump.start(10)
        collect_in_gui_thread()  # cyclic garbage collection in the GUI thread only (gui_gc.py)

    def _on_event(self, what: str, info: dict) -> None:
        """From the runner, on whichever thread: the GUI thread's own actions (STOP, Reset,
        Skip) are emitted at once, after anything queued before them; other threads queue."""
        if threading.current_thread() is self._gui_thread:
            self.pump()
            self.happened.emit(what, dict(info))
        else:
            self._events.put((what, dict(info)))

    def pump(self) -> None:
        """In the GUI thread: emit every event that has arrived, in order."""
        while True:
            try:
                what, info = self._events.get_nowait()
            except queue.Empty:
                return
            self.happened.emit(what, info)

    def _on_rows(self, rows: np.ndarray) -> None:
        cap = len(self._buf)
        rows = rows[-cap:]
        k = len(rows)
        with self._lock:
            if self._n + k > cap:  # keep the newest: shift the kept part to the front
                keep = cap - k
                self._buf[:keep] = self._buf[self._n - keep:self._n]
                self._n = keep
            self._buf[self._n:self._n + k] = rows
            self._n += k
            self.new_rows += k
            self.last_arrival = time.perf_counter()

    @property
    def samples(self) -> np.ndarray:
        """The buffered samples, oldest first (a copy, safe to keep)."""
        return self.snapshot()

    def snapshot(self) -> np.ndarray:
        with self._lock:
            return self._buf[:self._n].copy()

    def clear(self) -> None:
        with self._lock:
            self._n = 0

    @property
    def busy(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def start_next(self) -> None:
        """Run the next trial in a background thread (the runner blocks while it runs)."""
        if self.busy:
            return
        self.clear()

        def work():
            try:
                self.runner.start_next()
            except Exception as e:  # noqa: BLE001 - shown to the operator, never swallowed
                self._events.put((RunnerEvent.ERROR, {"reason": f"{type(e).__name__}: {e}"}))

        self._thread = threading.Thread(target=work, daemon=True, name="exotrial-trial")
        self._thread.start()


#: the session log's events the operator window lists (as the log words them)
WINDOW_SHOWN = frozenset(RunnerEvent(e) for e in (
    "trial_started", "trial_ended", "fault", "error", "refused", "calibrated", "tare", "tared",
    "notice", "worker_silent", "note", "warning"))


class _LogToWindow(logging.Handler):
    """The session log's records for the operator window's log list: the window shows the
    log's own words, through the bridge's queue (records come from the runner's threads)."""

    def __init__(self, bridge: RunnerBridge):
        super().__init__(logging.INFO)
        self.bridge = bridge

    def emit(self, record: logging.LogRecord) -> None:
        event = getattr(record, "event", "")
        if event in WINDOW_SHOWN:
            self.bridge._on_event(RunnerEvent.LOG, {"event": event, "message": record.getMessage(),
                                          "level": record.levelname})
