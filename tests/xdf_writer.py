"""A LabRecorder-style XDF recorder for the tests: it resolves streams, pulls them and writes
an XDF 1.0 file (the format LabRecorder writes: FileHeader, StreamHeader, Samples, ClockOffset
and StreamFooter chunks; https://github.com/sccn/xdf/wiki/Specifications), so that pyxdf can
check what a lab's recording beside a session holds. The tests use it only where LabRecorder's
own ``labrecorder`` wheel does not install (tests/test_lsl.py's ``_recorder_beside``)."""

from __future__ import annotations

import struct
import threading
import time
from xml.sax.saxutils import escape

import numpy as np
import pylsl


def _varlen(n: int) -> bytes:
    if n < 256:
        return bytes([1, n])
    if n < 2**32:
        return bytes([4]) + struct.pack("<I", n)
    return bytes([8]) + struct.pack("<Q", n)


def _chunk(tag: int, payload: bytes) -> bytes:
    return _varlen(len(payload) + 2) + struct.pack("<H", tag) + payload


class XdfRecorder:
    """Record every stream whose source_id starts with ``prefix`` until :meth:`stop`."""

    def __init__(self, prefix: str, expect: int, timeout: float = 20.0):
        found = pylsl.resolve_bypred(f"starts-with(source_id, '{prefix}')", minimum=expect,
                                     timeout=timeout)
        self.inlets = [pylsl.StreamInlet(i, max_buflen=120) for i in found]
        self.data: list[list] = [[] for _ in self.inlets]
        self.offsets: list[list] = [[] for _ in self.inlets]
        for k, inlet in enumerate(self.inlets):  # LabRecorder measures it while recording
            inlet.open_stream(timeout=5.0)
            self.offsets[k].append((pylsl.local_clock(), inlet.time_correction(timeout=2.0)))
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            for k, inlet in enumerate(self.inlets):
                d, ts = inlet.pull_chunk(timeout=0.0, max_samples=8192)
                if ts:
                    self.data[k].append((d, ts))
            time.sleep(0.01)

    def stop(self, path) -> None:
        time.sleep(0.3)
        self._stop.set()
        self._thread.join()
        with open(path, "wb") as f:
            f.write(b"XDF:")
            f.write(_chunk(1, b"<?xml version='1.0'?><info><version>1.0</version></info>"))
            for k, inlet in enumerate(self.inlets):
                self._stream(f, k + 1, inlet, self.data[k], self.offsets[k])

    @staticmethod
    def _stream(f, sid: int, inlet, data: list, offsets: list) -> None:
        info = inlet.info()
        head = struct.pack("<I", sid)
        f.write(_chunk(2, head + info.as_xml().encode()))
        fmt = info.channel_format()
        n_samples = 0
        first = last = 0.0
        for d, ts in data:
            body = bytearray(_varlen(len(ts)))
            for sample, stamp in zip(d, ts, strict=True):
                body += b"\x08" + struct.pack("<d", stamp)
                if fmt == pylsl.cf_string:
                    for v in sample:
                        b = str(v).encode()
                        body += _varlen(len(b)) + b
                else:
                    body += np.asarray(sample, dtype="<f4").tobytes()
            f.write(_chunk(3, head + bytes(body)))
            n_samples += len(ts)
            first, last = (first or ts[0]), ts[-1]
        for when, offset in offsets:
            f.write(_chunk(4, head + struct.pack("<dd", when - offset, offset)))
        footer = (f"<?xml version='1.0'?><info><first_timestamp>{first}</first_timestamp>"
                  f"<last_timestamp>{last}</last_timestamp><sample_count>{n_samples}"
                  f"</sample_count><clock_offsets>{escape('')}</clock_offsets></info>")
        f.write(_chunk(6, head + footer.encode()))
