"""The subject's display (Figure 5): two cursors on a scrolling field, nothing else."""

from __future__ import annotations

from PySide6.QtCore import QRectF, Qt
from PySide6.QtGui import QColor, QFont, QPainter, QPen
from PySide6.QtWidgets import QWidget

FIELD_RAD = 12.0  # cursor distance (rad of x) spanned by one screen width before it scrolls


class SubjectView(QWidget):
    """Target cursor at Omega_ref·t, the subject's at ∫Omega_h dt; the field scrolls with them."""

    def __init__(self):
        super().__init__()
        self.setWindowTitle("exotrial — subject display")
        self.setMinimumSize(320, 180)  # beside the operator window on a small screen
        self.x_ref = self.x_h = 0.0
        self.message = "Please wait"
        self.running = False

    def show_cursors(self, x_ref: float, x_h: float) -> None:
        self.x_ref, self.x_h, self.running, self.message = x_ref, x_h, True, ""
        self.update()

    def show_message(self, text: str) -> None:
        self.running, self.message = False, text
        self.update()

    def cursor_px(self) -> tuple[float, float]:
        """Screen x of the target and the subject's cursor (for tests and drawing)."""
        w = self.width()
        left = max(0.0, max(self.x_ref, self.x_h) - 0.75 * FIELD_RAD)  # scroll to keep in view
        scale = w / FIELD_RAD
        return (self.x_ref - left) * scale, (self.x_h - left) * scale

    def paintEvent(self, _event) -> None:
        p = QPainter(self)
        p.fillRect(self.rect(), QColor("#101820"))
        w, h = self.width(), self.height()
        if not self.running:
            p.setPen(QColor("white"))
            p.setFont(QFont("Sans", max(18, h // 8)))
            p.drawText(self.rect(), Qt.AlignCenter, self.message)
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
        p.end()

    @staticmethod
    def _cursor(p: QPainter, x: float, y: float, color: QColor) -> None:
        p.setPen(Qt.NoPen)
        p.setBrush(color)
        p.drawEllipse(QRectF(x - 18, y - 18, 36, 36))
