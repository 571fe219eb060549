"""Durable session storage.

Design (chosen over SWMR for simplicity and crash-safety): each trial is one HDF5 file, written
to ``<name>.tmp``, flushed, fsynced and renamed; the session manifest ``session.json`` is
rewritten the same way after every trial. A crash at any moment leaves every completed trial
intact and at worst a ``.tmp`` file that is never read. Existing files are never overwritten.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import hashlib
import io
import json
import os
import shutil
from pathlib import Path

import h5py
import numpy as np

from .. import __version__
from . import spill
from .errors import StorageError
from .ids import InvalidId, check_id, inside
from .reader import FORMAT, SESSION_FORMAT, read_manifest, read_trial
from .sessionlog import LOG_FILE
from .streams import StreamRecord, write_streams

MIN_FREE_BYTES = 200 * 1024 * 1024  # a trial is ~2 MB; refuse to start with < 200 MB free


class TrialKept(StorageError):  # noqa: N818 (reads as the event it is)
    """A trial that ran could not be written to its folder: it is kept (in ``record``, and in
    the spill file ``spilled`` unless that failed too) until it can be (``write_kept``)."""

    def __init__(self, message: str, record: tuple, spilled: Path | None):
        super().__init__(message)
        self.record, self.spilled = record, spilled


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    _fsync_dir(path.parent)


def _h5_image(plan_attrs: dict, channels: tuple, data: np.ndarray, attrs: dict, events: list,
              compression: str, streams: list[StreamRecord]) -> bytes:
    """One trial as the bytes of an HDF5 file. ``compression`` "gzip" (level 1, shuffled:
    ~40 % smaller, ~35 ms per 15 s trial) or "none" (~5 ms); HDF5 records the filter, so every
    reader reads both."""
    opts = ({"compression": "gzip", "compression_opts": 1, "shuffle": True}
            if compression == "gzip" else {})
    buf = io.BytesIO()
    with h5py.File(buf, "w") as f:
        f.attrs["format"] = FORMAT
        for k, v in {**plan_attrs, **attrs}.items():
            f.attrs[k] = "" if v is None else v
        g = f.create_group("channels")
        for i, (ch, unit) in enumerate(channels):
            ds = g.create_dataset(ch, data=np.ascontiguousarray(data[:, i]), **opts)
            ds.attrs["unit"] = unit
        f.create_dataset("events", data=events_array(events))
        write_streams(f, streams, opts)
    return buf.getvalue()


def events_array(events: list) -> np.ndarray:
    """A trial's events, ``(sample, what, value)`` tuples, as the file's ``events`` table."""
    return np.array([(k, str(w).encode(), v) for k, w, v in events],
                    dtype=[("sample", "i8"), ("what", "S16"), ("value", "f8")])


def _fsync_dir(d: Path) -> None:
    fd = os.open(d, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class SessionStore:
    """A session folder: manifest + one HDF5 file per trial."""

    in_memory = False  # storage/memory.MemoryStore: nothing written

    def __init__(self, folder: Path, manifest: dict):
        self.folder, self.manifest = Path(folder), manifest

    @classmethod
    def create(cls, root: Path, subject: str, meta: dict) -> SessionStore:
        check_id(subject)
        if meta.get("operator"):
            check_id(meta["operator"], "operator id")
        now = _dt.datetime.now().astimezone()
        stamp = now.strftime("%Y%m%d-%H%M%S")
        folder = Path(root) / subject / stamp
        if (Path(root) / subject).exists() and not inside(Path(root), Path(root) / subject):
            raise InvalidId(f"subject folder {Path(root) / subject} resolves outside the data "
                            f"folder {Path(root)}: remove the link or choose another id")
        n = 1
        while folder.exists():  # never reuse a folder
            n += 1
            folder = Path(root) / subject / f"{stamp}-{n}"
        folder.mkdir(parents=True)
        manifest = {"format": SESSION_FORMAT, "subject": subject, "created": stamp,
                    "created_at": now.isoformat(timespec="seconds"),
                    "software_version": __version__, **meta, "values": {}, "trials": []}
        store = cls(folder, manifest)
        store.save_manifest()
        return store

    def discard(self) -> bool:
        """Remove a session folder that holds nothing but its manifest and its log (a session
        whose rig never came up); True if removed. A folder with any trial in it is never
        touched."""
        own = {"session.json", LOG_FILE}
        if any(p.name not in own for p in self.folder.iterdir()):
            return False
        for name in own:
            (self.folder / name).unlink(missing_ok=True)
        self.folder.rmdir()
        with contextlib.suppress(OSError):  # the subject's folder, if this was its only one
            self.folder.parent.rmdir()
        return True

    def save_manifest(self) -> None:
        """StorageError (never a bare OSError) when it cannot be written: the previous one is
        intact (atomic replace), and a resume rebuilds what it missed from the trial files."""
        data = json.dumps(self.manifest, indent=2, default=str).encode()
        try:
            _atomic_write_bytes(self.folder / "session.json", data)
        except OSError as e:
            with contextlib.suppress(OSError):
                (self.folder / "session.json.tmp").unlink(missing_ok=True)
            raise StorageError(f"{self.folder / 'session.json'} could not be written ({e}): "
                               f"free space, then exotrial-run --resume {self.folder}") from e

    def set_value(self, name: str, value: float, provenance: dict) -> None:
        """A session value (Omega_ref, I_c calibrated) with where it came from."""
        self.manifest["values"][name] = {"value": value, **provenance}
        self.save_manifest()

    def check_free(self) -> None:
        """Refuse (StorageError) when the disk is too full to record a trial safely."""
        free = shutil.disk_usage(self.folder).free
        if free < MIN_FREE_BYTES:
            raise StorageError(f"{self.folder}: only {free // 2**20} MB free; free some disk "
                               "space before the next trial")

    def write_trial(self, plan_attrs: dict, channels: tuple, data: np.ndarray,
                    attrs: dict, events: list, streams: list[StreamRecord] | None = None) -> Path:
        """Write one trial durably; return its path. Refuses to overwrite.

        A trial run again (Repeat, or a required trial after a fault) is a new file with its
        attempt number, ``trial-0000-PREFERRED-1-a2.h5``: every run is kept. The free-space
        rule is for starting a trial (``check_free``); a trial that has run is written if it
        fits, and one that cannot be (disk full, I/O error) raises TrialKept with its record."""
        streams = list(streams or [])
        record = (plan_attrs, channels, data, attrs, events, streams)
        name, plan_attrs = self.next_name(plan_attrs)
        path = self.folder / name
        if path.exists():
            raise StorageError(f"{path}: already exists; exotrial never overwrites a trial")
        tmp = path.with_name(name + ".tmp")
        try:
            self._write_h5(tmp, plan_attrs, channels, data, attrs, events,
                           self.manifest.get("compression", "gzip"), streams)
        except OSError as e:  # disk full, I/O error: kept elsewhere, earlier ones intact
            with contextlib.suppress(OSError):
                tmp.unlink(missing_ok=True)
            raise self._kept(path, e, record) from e
        os.replace(tmp, path)
        _fsync_dir(self.folder)
        self._listed(name, plan_attrs, attrs)
        try:
            self.save_manifest()
        except StorageError as e:  # the trial is on disk; a resume lists it (adopt_orphans)
            raise StorageError(f"{name} is written, but the session's manifest could not be "
                               f"updated ({e}): free space, then exotrial-run --resume "
                               f"{self.folder} lists it") from e
        return path

    def next_name(self, plan_attrs: dict) -> tuple[str, dict]:
        """The file name of the trial ``plan_attrs`` plans, and its attributes with its
        attempt number (1 + the times this planned trial was recorded before)."""
        attempt = 1 + sum(t["seq"] == plan_attrs["seq"] for t in self.manifest["trials"])
        name = (f"trial-{plan_attrs['seq']:04d}-{plan_attrs['condition']}-"
                f"{plan_attrs['index']}{f'-a{attempt}' if attempt > 1 else ''}.h5")
        return name, {**plan_attrs, "attempt": attempt}

    def _listed(self, name: str, plan_attrs: dict, attrs: dict) -> None:
        """The trial in the manifest's list (in memory; save_manifest writes it)."""
        self.manifest["trials"].append({"file": name, **plan_attrs,
                                        "outcome": attrs.get("outcome")})

    def _kept(self, path: Path, e: OSError, record: tuple) -> TrialKept:
        """Keep a trial that could not be written: in a spill file elsewhere (and in memory)."""
        try:
            where = spill.keep(self.folder, path.name, *record)
            kept = f"kept in {where} and in memory"
        except OSError as e2:
            where, kept = None, f"kept in memory only (the spill folder failed too: {e2})"
        return TrialKept(f"{path.name} could not be written to {self.folder} ({e}): the trial "
                         f"is {kept}; earlier trials are intact. Free space on that disk, then "
                         f"Reset (or exotrial-run --resume {self.folder}) writes it before "
                         "anything else runs", record, where)

    def write_kept(self, kept: TrialKept) -> Path:
        """Write a kept trial now (TrialKept again if it still cannot be); its spill file goes."""
        path = self.write_trial(*kept.record)
        if kept.spilled is not None:
            spill.done(kept.spilled)
        return path

    def write_spilled(self) -> list[Path]:
        """Write every trial kept for this session in the spill folder (a resume does this
        before anything runs), in the order they ran; TrialKept if one still cannot be."""
        written = []
        for p in spill.waiting(self.folder):
            written.append(self.write_kept(TrialKept("", spill.load(p), p)))
        return written

    @staticmethod
    def _write_h5(tmp: Path, plan_attrs: dict, channels: tuple, data: np.ndarray, attrs: dict,
                  events: list, compression: str, streams: list[StreamRecord]) -> None:
        """The trial's HDF5 file, built in memory, then written, flushed and fsynced by plain
        file I/O, so a full disk or an I/O error is an OSError here. (HDF5 writing to the disk
        itself crashed the process with a segmentation fault when a 40 MB volume filled during
        ``flush``: h5py 3.16.)"""
        tmp.write_bytes(b"")  # fails at once where the folder takes no new file
        image = _h5_image(plan_attrs, channels, data, attrs, events, compression, streams)
        with open(tmp, "wb") as f:
            f.write(image)
            f.flush()
            os.fsync(f.fileno())

    def adopt_orphans(self) -> None:
        """A crash between a trial's rename and the manifest update leaves a complete trial file
        the manifest does not list: list it (the rename is atomic, so the file is whole)."""
        listed = {t["file"] for t in self.manifest["trials"]}
        orphans = sorted(p for p in self.folder.glob("trial-*.h5") if p.name not in listed)
        for p in orphans:
            attrs = read_trial(p).attrs
            keys = ("seq", "block", "condition", "index", "catch", "dropped", "coupled", "task")
            self.manifest["trials"].append({"file": p.name, **{k: attrs.get(k) for k in keys},
                                            "outcome": attrs.get("outcome")})
        if orphans:
            self.manifest["trials"].sort(key=lambda t: t["seq"])
            self.save_manifest()


def open_session(folder: str | Path) -> SessionStore:
    """Open an existing session folder to resume it, with clear errors; adopts orphan trials."""
    store = SessionStore(Path(folder), read_manifest(folder))
    store.adopt_orphans()
    return store


def file_sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()
