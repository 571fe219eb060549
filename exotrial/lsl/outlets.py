"""exotrial's LSL streams: the 1 kHz channels, the session's markers and, on a simulated rig,
the simulated subject's muscle truth (what the simulated amplifier hears). Pushed from the
session side in the chunks the worker's ring hands over, never from the 1 kHz tick.

Each sample's timestamp is its trial time on the LSL clock: ``clock0 + t``, where ``clock0`` is
the worker's ``perf_counter`` at the trial's start (messages.TrialStarted; on Linux it and LSL's
``local_clock`` are both CLOCK_MONOTONIC). In simulated time the trial's seconds pass faster
than the wall's, and the stamps say the trial's time, not the wall's.
"""

from __future__ import annotations

import numpy as np
import pylsl

from ..channels import CH, UNITS, Ch

#: the channels stream's channels (the issue's list: angle, velocity, torques, I_c, the cursors)
CHANNEL_NAMES = ("theta", "omega", "tau_s", "tau_cmd", "I_c", "e_x", "x_h", "x_ref")
#: the simulated subject's truth the simulated amplifier turns into EMG
TRUTH_NAMES = ("tau_mus", "a_flex", "a_ext")
RATE_HZ = 1000.0


def stream_ids(session_id: str, subject: str) -> dict[str, str]:
    """The streams' names and source_ids: the session and the subject in each."""
    base = f"exotrial-{subject}-{session_id}"
    return {"channels": f"{base}-channels", "markers": f"{base}-markers",
            "truth": f"{base}-simtruth"}


def _described(info: pylsl.StreamInfo, names: tuple[str, ...], session_id: str,
               subject: str) -> pylsl.StreamInfo:
    desc = info.desc()
    desc.append_child_value("manufacturer", "exotrial")
    desc.append_child_value("session", session_id)
    desc.append_child_value("subject", subject)
    chans = desc.append_child("channels")
    for n in names:
        c = chans.append_child("channel")
        c.append_child_value("label", n)
        c.append_child_value("unit", UNITS[Ch[n]])
    return info


def channel_outlet(names: tuple[str, ...], kind: str, stream: str, session_id: str,
                   subject: str) -> pylsl.StreamOutlet:
    info = pylsl.StreamInfo(stream, kind, len(names), RATE_HZ, pylsl.cf_float32, stream)
    return pylsl.StreamOutlet(_described(info, names, session_id, subject), chunk_size=0,
                              max_buffered=60)


class SessionOutlets:
    """The session's outlets (one set per session): ``trial_started`` gives each trial's
    clock, ``push`` sends the rows the worker's ring handed over, ``marker`` an event."""

    def __init__(self, session_id: str, subject: str, channels: bool, truth: bool):
        ids = stream_ids(session_id, subject)
        self.ids = ids
        self.channels = (channel_outlet(CHANNEL_NAMES, "exotrial", ids["channels"], session_id,
                                        subject) if channels else None)
        self.truth = (channel_outlet(TRUTH_NAMES, "exotrial-simtruth", ids["truth"],
                                     session_id, subject) if truth else None)
        markers = pylsl.StreamInfo(ids["markers"], "Markers", 1, pylsl.IRREGULAR_RATE,
                                   pylsl.cf_string, ids["markers"])
        markers.desc().append_child_value("session", session_id)
        markers.desc().append_child_value("subject", subject)
        self.markers = pylsl.StreamOutlet(markers) if channels else None
        self._cols = [CH[n] for n in CHANNEL_NAMES]
        self._truth_cols = [CH[n] for n in TRUTH_NAMES]
        self.clock0: float | None = None
        self._pending: list[np.ndarray] = []

    def trial_started(self, clock0: float) -> None:
        """The trial's t = 0 on the LSL clock; rows heard before it are sent now."""
        self.clock0 = clock0
        pending, self._pending = self._pending, []
        for rows in pending:
            self.push(rows)

    def trial_ended(self) -> None:
        for rows in self._pending:  # a worker that never said when it started: now
            self.push(rows, fallback=True)
        self._pending, self.clock0 = [], None

    def push(self, rows: np.ndarray, fallback: bool = False) -> None:
        """Send rows (samples × CHANNELS), stamped ``clock0 + t``."""
        if not len(rows):
            return
        if self.clock0 is None:
            if not fallback:
                self._pending.append(rows)
                return
            self.clock0 = pylsl.local_clock() - float(rows[-1, CH["t"]])
        stamps = (self.clock0 + rows[:, CH["t"]]).tolist()
        if self.channels is not None:
            self.channels.push_chunk(np.ascontiguousarray(rows[:, self._cols], np.float32),
                                     stamps)
        if self.truth is not None:
            self.truth.push_chunk(np.ascontiguousarray(rows[:, self._truth_cols], np.float32),
                                  stamps)

    def marker(self, text: str, t: float | None = None) -> None:
        """One marker, stamped at trial time ``t`` (None: now)."""
        if self.markers is None:
            return
        stamp = self.clock0 + t if t is not None and self.clock0 is not None else \
            pylsl.local_clock()
        self.markers.push_sample([text], stamp)

    def close(self) -> None:
        self.channels = self.truth = self.markers = None
