"""The lab's streams recorded with each trial: found and checked before the trial as the
sensors are (each problem one line naming the stream and what was expected), then heard by a
thread of their own during it, so that nothing of theirs can stop or delay the 1 kHz loop."""

from __future__ import annotations

import contextlib
import math
import threading
from dataclasses import dataclass, field

import numpy as np
import pylsl

from ..device.lsl_settings import StreamEntry
from ..storage.streams import StreamRecord

#: s: after one stream is found, how long the check looks for a second that matches too (liblsl
#: answers a resolve in waves: two streams that match were both found at 0.5 s here; once per
#: stream and session)
AMBIGUITY_S = 0.8


class StreamProblem(Exception):  # noqa: N818 (reads as what it is)
    """A stream missing, ambiguous or not what the rig file says (one line)."""


def _predicate(entry: StreamEntry) -> str:
    parts = [f"type='{entry.type}'"]
    if entry.name:
        parts.append(f"name='{entry.name}'")
    if entry.source_id:
        parts.append(f"source_id='{entry.source_id}'")
    return " and ".join(parts)


def labels_of(info: pylsl.StreamInfo) -> list[str]:
    """The channel labels the stream's description gives (desc/channels/channel/label)."""
    out, ch = [], info.desc().child("channels").child("channel")
    while not ch.empty():
        out.append(ch.child_value("label"))
        ch = ch.next_sibling()
    return out


def find(entry: StreamEntry, timeout: float) -> pylsl.StreamInlet:
    """The one stream ``entry`` names, open and checked; StreamProblem says what is wrong."""
    found = pylsl.resolve_bypred(_predicate(entry), minimum=1, timeout=timeout)
    if not found:
        raise StreamProblem(f"LSL {entry.label}: not found on the network within "
                            f"{timeout:g} s (is its app streaming?)")
    if len(found) == 1:  # a second of the same may answer a moment later: look once more
        found = pylsl.resolve_bypred(_predicate(entry), minimum=2, timeout=AMBIGUITY_S)
    if len(found) > 1:
        where = ", ".join(f"{i.source_id() or '?'}@{i.hostname()}" for i in found)
        raise StreamProblem(f"LSL {entry.label}: {len(found)} streams match ({where}); give "
                            "its source_id in the rig file")
    inlet = pylsl.StreamInlet(found[0], max_buflen=60, recover=True)
    try:
        info = inlet.info(timeout=timeout)  # the full description: the channels' labels
    except pylsl.util.TimeoutError:
        raise StreamProblem(f"LSL {entry.label}: found, but it did not describe itself within "
                            f"{timeout:g} s") from None
    problems = []
    if entry.channels is not None and info.channel_count() != entry.channels:
        problems.append(f"{info.channel_count()} channels, expected {entry.channels}")
    if entry.rate_hz is not None and not math.isclose(info.nominal_srate(), entry.rate_hz,
                                                      rel_tol=1e-3):
        problems.append(f"{info.nominal_srate():g} Hz, expected {entry.rate_hz:g} Hz")
    if entry.labels is not None:
        have = labels_of(info)
        if have != list(entry.labels):
            problems.append(f"channels {have}, expected {list(entry.labels)}")
    if problems:
        raise StreamProblem(f"LSL {entry.label}: " + "; ".join(problems))
    return inlet


@dataclass
class _Heard:
    stamps: list[np.ndarray] = field(default_factory=list)
    samples: list[np.ndarray] = field(default_factory=list)
    last_heard: float = math.nan  # local_clock() of the last chunk
    last_stamp: float = -math.inf


class StreamInlet:
    """One of the lab's streams, open for the whole session."""

    def __init__(self, entry: StreamEntry, inlet: pylsl.StreamInlet):
        self.entry = entry
        self.inlet = inlet
        self.info = inlet.info()
        self.inlet.open_stream(timeout=5.0)
        self.labels = labels_of(self.info) or [f"ch{i}" for i in range(self.info.channel_count())]
        self.heard = _Heard()

    def correction(self) -> tuple[float, float]:
        """LSL's time_correction to this machine's clock, s, and its uncertainty, s (NaN, NaN
        when the stream cannot answer: gone since the check, which the recording then marks)."""
        try:
            offset, _, uncertainty = self.inlet.time_correction_ex(timeout=2.0)
        except Exception:  # liblsl's TimeoutError, LostError: the stall watch says the rest
            return math.nan, math.nan
        return float(offset), float(uncertainty)

    def pull(self) -> int:
        """What has arrived; returns its sample count (0 from a stream that is gone)."""
        try:
            data, stamps = self.inlet.pull_chunk(timeout=0.0, max_samples=8192)
        except Exception:  # liblsl's LostError: silent from now on, which the watch marks
            return 0
        if not stamps:
            return 0
        self.heard.stamps.append(np.asarray(stamps, dtype=float))
        self.heard.samples.append(np.asarray(data, dtype=np.float32))
        self.heard.last_heard = pylsl.local_clock()
        self.heard.last_stamp = float(stamps[-1])
        return len(stamps)

    def discard(self) -> None:
        """Between trials: what arrived is not this trial's."""
        with contextlib.suppress(Exception):  # a stream gone: nothing to drop
            self.inlet.flush()
        self.heard = _Heard()


class TrialRecording:
    """The recorded streams during one trial: a thread pulls each inlet every few ms; the
    session's ``stopped`` hook hears at once of a stream that falls silent mid-trial."""

    POLL_S = 0.005

    def __init__(self, inlets: list[StreamInlet], stall_s: float, stopped=None):
        self.inlets = inlets
        self.stall_s = stall_s
        self.stopped_hook = stopped
        self.stopped_at: dict[str, float] = {}  # stream name -> local_clock when it fell silent
        self.offsets: dict[str, tuple[float, float]] = {}
        self._end_stamp: float | None = None
        self._done = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        for inlet in self.inlets:
            inlet.discard()
            self.offsets[inlet.entry.name or inlet.entry.type] = inlet.correction()
        self._started = pylsl.local_clock()
        self._thread = threading.Thread(target=self._run, name="lsl-recording", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._done.is_set():
            now = pylsl.local_clock()
            for inlet in self.inlets:
                inlet.pull()
                self._watch(inlet, now)
            if self._end_stamp is not None and self._all_past_end():
                break
            self._done.wait(self.POLL_S)

    def _watch(self, inlet: StreamInlet, now: float) -> None:
        name = inlet.entry.name or inlet.entry.type
        last = inlet.heard.last_heard
        since = now - (last if math.isfinite(last) else self._started)
        if name not in self.stopped_at and since > self.stall_s and not self._past_end(inlet):
            self.stopped_at[name] = now - since
            if self.stopped_hook:
                self.stopped_hook(inlet.entry, since)

    def _past_end(self, inlet: StreamInlet) -> bool:
        if self._end_stamp is None:
            return False
        offset = self.offsets.get(inlet.entry.name or inlet.entry.type, (0.0, 0.0))[0]
        offset = offset if math.isfinite(offset) else 0.0
        return inlet.heard.last_stamp + offset >= self._end_stamp - 1.5 / max(
            inlet.info.nominal_srate(), 1.0)

    def _all_past_end(self) -> bool:
        return all(self._past_end(i) or (i.entry.name or i.entry.type) in self.stopped_at
                   for i in self.inlets)

    def finish(self, clock0: float, t_end: float) -> list[StreamRecord]:
        """After the trial: wait for the samples up to its end (at most ``stall_s`` of quiet),
        then each stream's record on the trial clock."""
        self._end_stamp = clock0 + t_end
        if self._thread is not None:
            self._thread.join(timeout=self.stall_s + 2.0)
        self._done.set()
        return [self._record(inlet, clock0, t_end) for inlet in self.inlets]

    def _record(self, inlet: StreamInlet, clock0: float, t_end: float) -> StreamRecord:
        name = inlet.entry.name or inlet.entry.type
        offset, uncertainty = self.offsets[name]
        offset = offset if math.isfinite(offset) else 0.0  # none measured: the same clock
        n_ch = inlet.info.channel_count()
        h = inlet.heard
        stamps = np.concatenate(h.stamps) if h.stamps else np.empty(0)
        data = np.concatenate(h.samples) if h.samples else np.empty((0, n_ch), np.float32)
        t = stamps + offset - clock0
        keep = (t >= 0.0) & (t <= t_end + 1e-9)
        stopped = name in self.stopped_at
        attrs = {"clock_offset_s": offset, "clock_offset_uncertainty_s": uncertainty,
                 "stopped_at_s": float(t[keep][-1]) if stopped and keep.any() else
                 (0.0 if stopped else math.nan),
                 "hostname": inlet.info.hostname(), "created_at": inlet.info.created_at(),
                 "samples_outside_trial": int((~keep).sum())}
        return StreamRecord(name=name, type=inlet.info.type(), source_id=inlet.info.source_id(),
                            rate_hz=inlet.info.nominal_srate(), labels=inlet.labels,
                            unit=inlet.entry.unit, t=t[keep], data=data[keep], attrs=attrs)
