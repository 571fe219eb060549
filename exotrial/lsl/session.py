"""A session's Lab Streaming Layer: its outlets, the simulated amplifier (simulated rigs), the
lab's streams checked before each trial and recorded during it. The session runner holds one
when its rig file has an ``lsl:`` section that asks for anything (docs/lsl.md)."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Callable

import numpy as np

from ..channels import CH
from ..device.lsl_settings import StreamEntry
from ..device.rigfile import RigFile
from ..storage.streams import StreamRecord
from .inlets import StreamInlet, StreamProblem, TrialRecording, find
from .outlets import SessionOutlets

#: s: how long the simulated amplifier may take to start and be found
AMPLIFIER_START_S = 20.0
#: s: how long the check before a trial looks for a stream already open (it answers at once
#: when there; not 0.5 s: liblsl 1.18's resolve given exactly 0.5 s took 5.5 s here)
LOST_S = 0.6


class SessionLsl:
    """What the runner calls: ``trial_begins``/``started``/``rows``/``trial_done`` around each
    trial, ``check`` before it, ``marker`` for events, ``close`` at the end."""

    def __init__(self, rig: RigFile, session_id: str, subject: str, seed: int,
                 warn: Callable[[str], None]):
        self.settings = rig.lsl
        self.warn = warn
        self.outlets = SessionOutlets(session_id, subject, channels=self.settings.outlets,
                                      truth=self.settings.simulated_emg is not None)
        self.amplifier: subprocess.Popen | None = None
        if self.settings.simulated_emg is not None:
            self.amplifier = self._start_amplifier(session_id, seed)
        self.inlets: dict[str, StreamInlet] = {}
        self.recording: TrialRecording | None = None
        self._pending_start = ""  # the next trial's start marker, sent at its t = 0
        self._catch = False  # the running trial is a catch trial: its I_c steps are marked
        self._last_ic: float | None = None
        self._stopped_last: set[str] = set()  # the streams that stopped in the last trial

    def _start_amplifier(self, session_id: str, seed: int) -> subprocess.Popen:
        amp = self.settings.simulated_emg
        assert amp is not None
        cmd = [sys.executable, "-m", "exotrial.lsl.sim_emg",
               "--truth", self.outlets.ids["truth"], "--parent", str(os.getpid()),
               "--name", amp.name, "--session", session_id, "--rate", str(amp.rate_hz),
               "--gain-mV", str(amp.gain_mV), "--noise-uV", str(amp.noise_uV),
               "--seed", str(seed)]
        return subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL)

    # ---- before a trial ------------------------------------------------------------------
    def check(self) -> str:
        """Every recorded stream present and as the rig file says: "" or the first problem,
        one line. A stream found is opened once and kept open for the session."""
        timeout = self.settings.resolve_timeout_s
        for entry in self.settings.record:
            key = entry.name or entry.type
            inlet = self.inlets.get(key)
            if inlet is not None and not self._lost(inlet):
                continue
            wait = (AMPLIFIER_START_S if self.amplifier is not None and not self.inlets
                    and self._simulated(entry) else timeout)
            try:
                self.inlets[key] = StreamInlet(entry, find(entry, wait))
            except StreamProblem as e:
                self.inlets.pop(key, None)
                return str(e)
            except Exception as e:  # liblsl's own errors: one line, never a traceback
                self.inlets.pop(key, None)
                return f"LSL {entry.label}: cannot be opened ({type(e).__name__}: {e})"
        return ""

    def _simulated(self, entry: StreamEntry) -> bool:
        amp = self.settings.simulated_emg
        return amp is not None and entry.name == amp.name

    @staticmethod
    def _lost(inlet: StreamInlet) -> bool:
        import pylsl

        found = pylsl.resolve_bypred(f"source_id='{inlet.info.source_id()}' and "
                                     f"name='{inlet.info.name()}'", minimum=1, timeout=LOST_S)
        return not found

    # ---- around a trial ------------------------------------------------------------------
    def trial_begins(self, label: str, seq: int, catch: str) -> None:
        self._pending_start = f"trial_start {label} seq={seq}" + (f" catch={catch}"
                                                                   if catch else "")
        self._catch = bool(catch)
        self._last_ic = None
        if self.inlets:
            self.recording = TrialRecording(list(self.inlets.values()), self.settings.stall_s,
                                            self._stopped)
            self.recording.start()

    def started(self, clock0: float) -> None:
        """The trial's clock started (the worker's TrialStarted)."""
        self.outlets.trial_started(clock0)
        self.outlets.marker(self._pending_start, 0.0)

    def rows(self, rows: np.ndarray) -> None:
        """The rows the worker's ring handed over: to the outlets, and catch on/off."""
        self.outlets.push(rows)
        if self._catch and len(rows):
            ic = rows[:, CH["I_c"]]
            prev = self._last_ic if self._last_ic is not None else ic[0]
            steps = np.flatnonzero(np.diff(np.r_[prev, ic]) != 0.0)
            for k in steps:
                on = ic[k] == 0.0
                self.outlets.marker(f"catch_{'on' if on else 'off'} I_c={ic[k]:.4f}",
                                    float(rows[k, CH["t"]]))
            self._last_ic = float(ic[-1])

    def trial_done(self, label: str, outcome: str, data: np.ndarray) -> list[StreamRecord]:
        """The trial ended: its end marker, and each recorded stream on the trial clock."""
        t_end = float(data[-1, CH["t"]]) if len(data) else 0.0
        self.outlets.marker(f"trial_end {label} outcome={outcome}", t_end)
        clock0 = self.outlets.clock0
        self.outlets.trial_ended()
        rec, self.recording = self.recording, None
        if rec is None:
            return []
        records = rec.finish(clock0 if clock0 is not None else 0.0, t_end)
        self._stopped_last = {r.name for r in records if r.stopped}
        return records

    def summary(self) -> str:
        """One line for the operator: the outlets, and each recorded stream as the last check
        and the running (or last) trial left it. No network call: cheap enough for every
        refresh of the operator window."""
        parts = [f"outlets {'on' if self.settings.outlets else 'off'}"]
        rec = self.recording
        for entry in self.settings.record:
            key = entry.name or entry.type
            inlet = self.inlets.get(key)
            if inlet is None:
                state = "not found yet (looked for before each trial)"
            elif rec is not None and key in rec.stopped_at:
                state = "stopped mid-trial"
            elif rec is None and key in self._stopped_last:
                state = "stopped in the last trial"
            else:
                shape = f"{inlet.info.channel_count()} ch, {inlet.info.nominal_srate():g} Hz"
                state = f"{'recording' if rec is not None else 'found'} ({shape})"
            parts.append(f"{entry.label}: {state}")
        return "; ".join(parts)

    def _stopped(self, entry: StreamEntry, silent_s: float) -> None:
        self.warn(f"LSL {entry.label} stopped mid-trial (silent {silent_s:.1f} s): the trial "
                  "goes on and is kept, its file marks where the stream stopped")

    def marker(self, text: str) -> None:
        self.outlets.marker(text)

    def close(self) -> None:
        """The inlets first (so that none sees its stream go), the amplifier (it hears the
        outlets), then the outlets."""
        self.recording = None
        self.inlets.clear()
        if self.amplifier is not None:
            self.amplifier.terminate()
            try:
                self.amplifier.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.amplifier.kill()
            self.amplifier = None
        self.outlets.close()
