"""Qt bridge: session-runner events (from its thread) to Qt signals; samples to a buffer.

The runner knows nothing of Qt; it calls listeners and sample taps. This bridge turns events
into a queued Qt signal (safe across threads) and keeps the latest samples in a bounded deque the
GUI drains at its frame rate — the GUI never blocks the runner or the worker.
"""

from __future__ import annotations

import threading
from collections import deque

import numpy as np
from PySide6.QtCore import QObject, Signal

from ..session.runner import SessionRunner


class RunnerBridge(QObject):
    event = Signal(str, dict)

    def __init__(self, runner: SessionRunner, keep_s: float = 10.0, dt: float = 1e-3):
        super().__init__()
        self.runner = runner
        self.samples: deque = deque(maxlen=int(keep_s / dt))
        self.new_rows = 0
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        runner.listeners.append(lambda what, info: self.event.emit(what, dict(info)))
        runner.live.append(self._on_rows)

    def _on_rows(self, rows: np.ndarray) -> None:
        with self._lock:
            self.samples.extend(rows)
            self.new_rows += len(rows)

    def snapshot(self) -> np.ndarray:
        """The buffered samples as an array (oldest first)."""
        with self._lock:
            return np.array(self.samples) if self.samples else np.empty((0, 15))

    def clear(self) -> None:
        with self._lock:
            self.samples.clear()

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
                self.event.emit("error", {"reason": f"{type(e).__name__}: {e}"})

        self._thread = threading.Thread(target=work, daemon=True, name="exotrial-trial")
        self._thread.start()
