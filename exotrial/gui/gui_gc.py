"""Python's cyclic garbage collection run in the GUI thread only, while a session's bridge
lives: a collection that starts in the trial thread can free Qt objects there, and Qt then
crashes in the GUI thread (seen here: an intermittent segfault of tests/test_gui.py in Qt's
event loop while the trial thread wrote HDF5, once more Python modules, pylsl's, were loaded).
The same remedy as pyqtgraph's ``GarbageCollector``, with automatic collection given back when
the last session using it closes (a session's runner calls :meth:`GuiThreadCollector.release`
as it closes), so that what runs after a window, in the same process, collects as usual."""

from __future__ import annotations

import gc
import threading

from PySide6.QtCore import QObject, QTimer

_lock = threading.Lock()
_holders = 0


class GuiThreadCollector(QObject):
    """Collects on a timer in the thread that made it (the GUI's), generation by generation
    as the interpreter would; automatic collection is off while any collector lives."""

    def __init__(self, parent: QObject, interval_ms: int = 500):
        super().__init__(parent)
        global _holders
        with _lock:
            _holders += 1
            gc.disable()
        self.threshold = gc.get_threshold()
        self._released = False
        self._timer = QTimer(self)
        self._timer.timeout.connect(self.check)
        self._timer.start(interval_ms)

    def check(self) -> None:
        """What automatic collection would have done by now."""
        if self._released:
            return
        l0, l1, l2 = gc.get_count()
        if l2 > self.threshold[2]:
            gc.collect(2)
        elif l1 > self.threshold[1]:
            gc.collect(1)
        elif l0 > self.threshold[0]:
            gc.collect(0)


    def release(self) -> None:
        """Its session closed: the last collector released gives automatic collection back
        (once per collector; safe from any thread: no Qt call)."""
        global _holders
        with _lock:
            if self._released:
                return
            self._released = True
            _holders = max(0, _holders - 1)
            if _holders == 0:
                gc.enable()
