"""Python's cyclic garbage collection in the GUI thread only, from the first session window on
(the remedy pyqtgraph's ``GarbageCollector`` gives): a collection that starts in another thread
(the trial thread, the device client's, a library's) can free Qt objects there, and Qt then
crashes in the GUI thread. Seen here: an intermittent segfault in Qt's event loop while the
trial thread wrote HDF5, once pylsl's modules were loaded too (more objects, other collection
moments); then, with collection given back when a session closed, a window's Qt objects freed
by another thread in the whole suite. So once a process has shown a session's window, its
collections are the GUI thread's for good, generation by generation as the interpreter's, a
full one at most every :data:`FULL_EVERY_S` (the interpreter's own heuristic, a full collection
only when a quarter of the old objects are new, is not reachable from Python: without a bound,
the test suite's later tests each paid one)."""

from __future__ import annotations

import gc
import threading
import time

from PySide6.QtCore import QCoreApplication, QObject, QTimer

_lock = threading.Lock()
_collector: GuiThreadCollector | None = None


#: s: the least time between two full (generation 2) collections
FULL_EVERY_S = 30.0


class GuiThreadCollector(QObject):
    """Collects on a timer in the GUI thread; automatic collection is off from then on."""

    def __init__(self, parent: QObject, interval_ms: int = 500):
        super().__init__(parent)
        self.threshold = gc.get_threshold()
        self._last_full = time.monotonic()
        gc.disable()
        self._timer = QTimer(self)
        self._timer.timeout.connect(self.check)
        self._timer.start(interval_ms)

    def check(self) -> None:
        """What automatic collection would have done by now."""
        l0, l1, l2 = gc.get_count()
        if l2 > self.threshold[2] and time.monotonic() - self._last_full > FULL_EVERY_S:
            gc.collect(2)
            self._last_full = time.monotonic()
        elif l1 > self.threshold[1]:
            gc.collect(1)
        elif l0 > self.threshold[0]:
            gc.collect(0)


def collect_in_gui_thread() -> GuiThreadCollector:
    """The process's one collector, made in (and owned by the application of) the GUI thread."""
    global _collector
    with _lock:
        if _collector is None:
            app = QCoreApplication.instance()
            assert app is not None, "a QApplication first"
            _collector = GuiThreadCollector(app)
        return _collector
