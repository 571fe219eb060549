"""Session setup: subject, operator, protocol (validated on pick), rig, data folder, resume.

Paths are shown whole, elided in the middle (the full path in the tooltip); the last protocol,
rig, data folder and operator id are remembered between launches (``QSettings``, organisation
"exotrial"), with the operator window's geometry and the subject display's screen.
"""

from __future__ import annotations

from pathlib import Path

from PySide6.QtCore import QSettings, Qt
from PySide6.QtWidgets import (
    QDialog,
    QDialogButtonBox,
    QFileDialog,
    QFormLayout,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QPushButton,
    QWidget,
)

from ..device.rigfile import load_rig
from ..protocol import ProtocolError, expand, expected_duration_s, load_protocol
from ..protocol.bundled import resolve
from ..storage.ids import id_problem


def settings() -> QSettings:
    """What the GUI remembers between launches: the setup's choices, the operator window's
    geometry and the screen the subject display went to."""
    return QSettings("exotrial", "exotrial-gui")


class SetupDialog(QDialog):
    """Defaults let a newcomer press Start and see a simulated session run."""

    def __init__(self, protocol: str, rig: str, subject: str, out: str, operator: str = ""):
        super().__init__()
        self.setWindowTitle("exotrial — new session")
        self.setMinimumWidth(640)
        form = QFormLayout(self)
        self.shown: dict[str, QLabel] = {}  # the resolved path under each path field
        self.subject = QLineEdit(subject)
        self.operator = QLineEdit(operator)
        self.protocol = self._path_row(form, "Protocol", protocol, "YAML (*.yaml *.yml)")
        self.rig = self._path_row(form, "Rig", rig, "YAML (*.yaml *.yml)")
        self.out = QLineEdit(out)
        self.resume = QLineEdit()
        self.resume.setPlaceholderText("session folder to resume (optional)")
        form.insertRow(0, "Subject id", self.subject)
        form.insertRow(1, "Operator", self.operator)
        form.addRow("Data folder", self.out)
        form.addRow("Resume", self.resume)
        self.problems = QLabel()
        self.problems.setWordWrap(True)
        self.problems.setStyleSheet("color:#b00020")
        form.addRow(self.problems)
        ok, cancel = QDialogButtonBox.StandardButton.Ok, QDialogButtonBox.StandardButton.Cancel
        self.buttons = QDialogButtonBox(ok | cancel)
        self.buttons.button(QDialogButtonBox.StandardButton.Ok).setText("Start")
        self.buttons.accepted.connect(self._remember)
        self.buttons.accepted.connect(self.accept)
        self.buttons.rejected.connect(self.reject)
        form.addRow(self.buttons)
        for edit in (self.protocol, self.rig, self.subject, self.operator):
            edit.textChanged.connect(self.validate)
        for edit in (self.protocol, self.rig):
            edit.textChanged.connect(lambda _t, e=edit: self._show_path(e))
            self._show_path(edit)
        self.validate()

    @staticmethod
    def remembered() -> dict:
        """The protocol, rig, data folder and operator id chosen at the last Start (empty the
        first time)."""
        s = settings()
        return {k: s.value(k) for k in ("protocol", "rig", "out", "operator") if s.value(k)}

    def _remember(self) -> None:
        s = settings()
        for key, edit in (("protocol", self.protocol), ("rig", self.rig), ("out", self.out),
                          ("operator", self.operator)):
            s.setValue(key, edit.text())

    def _show_path(self, edit: QLineEdit) -> None:
        """The whole path (a bundled name resolved), elided in the middle; full in the tooltip."""
        kind = "protocols" if edit is self.protocol else "rigs"
        try:
            full = str(resolve(kind, edit.text()).resolve())
        except (OSError, ValueError):
            full = edit.text()
        label = self.shown[kind]
        label.setText(label.fontMetrics().elidedText(full, Qt.TextElideMode.ElideMiddle, 560))
        label.setToolTip(full)
        edit.setToolTip(full)

    def _path_row(self, form: QFormLayout, label: str, value: str, filt: str) -> QLineEdit:
        edit = QLineEdit(value)
        browse = QPushButton("…")
        browse.clicked.connect(lambda: self._browse(edit, filt))
        row = QWidget()
        lay = QHBoxLayout(row)
        lay.setContentsMargins(0, 0, 0, 0)
        lay.addWidget(edit, 1)
        lay.addWidget(browse)
        form.addRow(label, row)
        shown = QLabel()
        shown.setStyleSheet("color:#777")
        form.addRow("", shown)
        self.shown["protocols" if label == "Protocol" else "rigs"] = shown
        return edit

    def _browse(self, edit: QLineEdit, filt: str) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Choose a file", edit.text(), filt)
        if path:
            edit.setText(path)

    def validate(self) -> bool:
        """Check protocol and rig now; show every problem with file:line and the hint."""
        msgs = []
        if not self.subject.text().strip():
            msgs.append("Enter a subject id.")
        elif problem := id_problem(self.subject.text().strip()):
            msgs.append(problem)
        if self.operator.text().strip() and (
                problem := id_problem(self.operator.text().strip(), "operator id")):
            msgs.append(problem)
        try:
            p = load_protocol(self.protocol.text())
            plans = expand(p)
            summary = (f"{p.name}: {len(plans)} trials, about "
                       f"{expected_duration_s(p, plans) / 60:.1f} min")
        except ProtocolError as e:
            msgs += [str(x) for x in e.problems]
            summary = ""
        try:
            load_rig(self.rig.text())
        except ProtocolError as e:
            msgs += [str(x) for x in e.problems]
        ok = not msgs
        self.problems.setStyleSheet("color:#b00020" if msgs else "color:#206020")
        self.problems.setText("\n".join(msgs) if msgs else summary)
        self.buttons.button(QDialogButtonBox.StandardButton.Ok).setEnabled(ok)
        return ok

    def values(self) -> dict:
        return {"subject": self.subject.text().strip(), "operator": self.operator.text().strip(),
                "protocol": self.protocol.text(), "rig": self.rig.text(), "out": self.out.text(),
                "resume": self.resume.text().strip() or None,
                "resume_exists": bool(self.resume.text().strip())
                and Path(self.resume.text().strip()).exists()}
