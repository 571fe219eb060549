"""The subject's display (Figure 5): two cursors on a scrolling field, nothing else; and the
timing of its frames as they reach the screen.

Where OpenGL is there (a real X or Wayland display), the display is a ``QOpenGLWidget`` and its
frames are timed by ``frameSwapped``: the moment each frame's buffer swap was issued, which is
what PsychoPy reports and a reviewer means by dropped frames (a frame over 1.5 refresh periods).
Where it is not (offscreen, CI), the same painting runs on a plain ``QWidget`` and each frame
is timed when its paint ends ("timer": the 60 Hz timer's pace, not the screen's), and the
trial's attributes say which (``frame_timing``).
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np
from PySide6.QtCore import QPointF, QRectF, Qt
from PySide6.QtGui import (
    QColor,
    QFont,
    QFontMetricsF,
    QGuiApplication,
    QOpenGLContext,
    QPainter,
    QPen,
    QStaticText,
)
from PySide6.QtOpenGLWidgets import QOpenGLWidget
from PySide6.QtWidgets import QWidget

FIELD_RAD = 12.0  # cursor distance (rad of x) spanned by one screen width before it scrolls
DROPPED_FACTOR = 1.5  # a frame interval over this many refresh periods is a dropped frame
NO_GL_PLATFORMS = ("offscreen", "minimal", "vnc")


class FrameClock:
    """The intervals between frames while a trial records them."""

    def __init__(self) -> None:
        self._recording = False
        self._last = 0.0
        self.intervals: list[float] = []
        self._all: list[float] = []  # every interval recorded, for benches

    @property
    def recording(self) -> bool:
        return self._recording

    @recording.setter
    def recording(self, on: bool) -> None:
        """A trial's frames start afresh: the first interval is never the wait since the last
        trial's last frame (with swap timing no frame is drawn between trials, so that wait,
        17 s in a demo session, had been each later trial's longest 'frame')."""
        if on and not self._recording:
            self._last = 0.0
        self._recording = on

    def tick(self) -> None:
        now = time.perf_counter()
        if self.recording:
            if self._last:
                self.intervals.append(now - self._last)
                self._all.append(now - self._last)
            self._last = now
        else:
            self._last = 0.0

    def stats(self, refresh_hz: float, source: str) -> dict:
        """This trial's frame timing (always every attribute: ``frames`` 0 when none was
        drawn), and a fresh count for the next trial."""
        f = np.array(self.intervals)
        frames = len(f) + 1 if len(f) else 0
        self.intervals, self._last = [], 0.0
        period = 1.0 / refresh_hz
        pick = (lambda fn: float(fn(f))) if len(f) else (lambda fn: float("nan"))
        return {"frames": frames, "frame_interval_median_s": pick(np.median),
                "frame_interval_p99_s": pick(lambda x: np.percentile(x, 99)),
                "frame_interval_max_s": pick(np.max),
                "frames_dropped": int(np.count_nonzero(f > DROPPED_FACTOR * period)),
                "refresh_hz": float(refresh_hz), "frame_timing": source}

    def intervals_all(self) -> np.ndarray:
        return np.array(self._all)


if TYPE_CHECKING:  # the widget it is mixed into, as the type checker should see it
    _Widget = QWidget
else:
    _Widget = object


class _Field(_Widget):
    """The display's state and painting, shared by the plain and the OpenGL widget."""

    timing_source = "timer"

    def _init_field(self) -> None:
        self.setWindowTitle("exotrial — subject display")
        self.setMinimumSize(320, 180)  # beside the operator window on a small screen
        self.x_ref = self.x_h = 0.0
        self.message = "Please wait"
        #: the message laid out once, drawn each frame: (text, (w, h), QStaticText, QFont)
        self._text: tuple[str, tuple[int, int], QStaticText, QFont] | None = None
        self.running = False
        self.frame_clock = FrameClock()

    def show_cursors(self, x_ref: float, x_h: float) -> None:
        self.x_ref, self.x_h, self.running, self.message = x_ref, x_h, True, ""
        self.update()

    def show_message(self, text: str) -> None:
        self.running, self.message = False, text
        self.update()

    def refresh_hz(self) -> float:
        """The screen's refresh rate (60 where it does not say)."""
        screen = self.screen()
        rate = screen.refreshRate() if screen is not None else 0.0
        return rate if rate and rate > 1 else 60.0


    def cursor_px(self) -> tuple[float, float]:
        """Screen x of the target and the subject's cursor (for tests and drawing)."""
        w = self.width()
        left = max(0.0, max(self.x_ref, self.x_h) - 0.75 * FIELD_RAD)  # scroll to keep in view
        scale = w / FIELD_RAD
        return (self.x_ref - left) * scale, (self.x_h - left) * scale

    def _paint(self, p: QPainter) -> None:
        p.fillRect(self.rect(), QColor("#101820"))
        w, h = self.width(), self.height()
        if not self.running:
            p.setPen(QColor("white"))
            if self._text is None or self._text[:2] != (self.message, (w, h)):
                # laid out once per message and size: drawText laid the glyphs out again
                # every frame (1.2 ms of a 60 fps frame offscreen, bench/gui.py)
                font = _fitting_font(self.message, w, h)
                static = QStaticText(self.message)
                static.prepare(p.transform(), font)
                self._text = (self.message, (w, h), static, font)
            static, font = self._text[2], self._text[3]
            p.setFont(font)
            box = static.size()
            p.drawStaticText(QPointF((w - box.width()) / 2, (h - box.height()) / 2), static)
            return
        left = max(0.0, max(self.x_ref, self.x_h) - 0.75 * FIELD_RAD)
        scale = w / FIELD_RAD
        p.setPen(QPen(QColor("#2e4050"), 2))
        first = int(left)  # field marks every 1 rad scroll with the cursors
        for k in range(first, first + int(FIELD_RAD) + 2):
            x = (k - left) * scale
            p.drawLine(int(x), int(h * 0.15), int(x), int(h * 0.85))
        xr, xh = self.cursor_px()
        self._cursor(p, xr, h * 0.35, QColor("#e8b04a"))  # target
        self._cursor(p, xh, h * 0.65, QColor("#4ad2e8"))  # subject

    @staticmethod
    def _cursor(p: QPainter, x: float, y: float, color: QColor) -> None:
        p.setPen(Qt.PenStyle.NoPen)
        p.setBrush(color)
        p.drawEllipse(QRectF(x - 18, y - 18, 36, 36))


def _fitting_font(text: str, w: int, h: int) -> QFont:
    """An eighth of the display's height, smaller where the message would not fit 90 % of
    its width (a long instruction on a 16:9 screen was cut at both ends)."""
    font = QFont("Sans", max(12, h // 8))
    wide = QFontMetricsF(font).horizontalAdvance(text)
    if wide > 0.9 * w:
        font.setPointSizeF(max(12.0, font.pointSizeF() * 0.9 * w / wide))
    return font


class SubjectView(_Field, QWidget):
    """Target cursor at Omega_ref·t, the subject's at ∫Omega_h dt; the field scrolls with them.
    A plain widget: each frame timed when its paint ends."""

    def __init__(self):
        QWidget.__init__(self)
        self._init_field()

    def paintEvent(self, _event) -> None:
        p = QPainter(self)
        self._paint(p)
        p.end()
        self.frame_clock.tick()


class GLSubjectView(_Field, QOpenGLWidget):
    """The same display in an OpenGL widget: each frame timed by its buffer swap."""

    timing_source = "swap"

    def __init__(self):
        QOpenGLWidget.__init__(self)
        self._init_field()
        self.frameSwapped.connect(self.frame_clock.tick)

    def paintGL(self) -> None:
        p = QPainter(self)
        self._paint(p)
        p.end()


def subject_view() -> SubjectView | GLSubjectView:
    """The OpenGL display where an OpenGL context can be made, the plain one elsewhere."""
    if QGuiApplication.platformName() in NO_GL_PLATFORMS:
        return SubjectView()
    ctx = QOpenGLContext()
    return GLSubjectView() if ctx.create() else SubjectView()
