"""Lossless single-producer / single-consumer sample ring in shared memory.

Layout: a header of two int64 counters (rows written, rows read) followed by ``capacity`` rows
of ``width`` float64. The worker writes a row, then advances the write counter; the reader copies
rows up to it, then advances the read counter. Both counters only grow, so a reader can always
tell how far behind it is. In real time a full ring never blocks the control loop: the oldest
unread rows are overwritten and the reader is *told* how many it missed. In simulated time the
writer waits for the reader instead (back-pressure), so nothing is lost.
"""

from __future__ import annotations

import time
from multiprocessing import shared_memory

import numpy as np

HEADER = 2  # int64 words


class SampleRing:
    def __init__(self, width: int, capacity: int = 1 << 16, name: str | None = None):
        self.width, self.capacity = width, capacity
        size = 8 * HEADER + 8 * width * capacity
        self.owner = name is None
        self.shm = shared_memory.SharedMemory(name=name, create=self.owner, size=size)
        self.head = np.ndarray((HEADER,), dtype=np.int64, buffer=self.shm.buf)
        self.rows = np.ndarray((capacity, width), dtype=np.float64, buffer=self.shm.buf,
                               offset=8 * HEADER)
        if self.owner:  # the creator unlinks it (a spawned worker shares its resource tracker)
            self.head[:] = 0

    @property
    def name(self) -> str:
        return self.shm.name

    # ---- producer (worker) ---------------------------------------------------------------
    def put(self, row: tuple | np.ndarray, block: bool = False, timeout: float = 5.0) -> bool:
        """Write one row; with ``block`` wait while the ring is full (False on timeout)."""
        w = int(self.head[0])
        if block and w - int(self.head[1]) >= self.capacity:
            deadline = time.monotonic() + timeout
            while w - int(self.head[1]) >= self.capacity:
                if time.monotonic() > deadline:
                    return False
                time.sleep(0.0005)
        self.rows[w % self.capacity] = row
        self.head[0] = w + 1
        return True

    def put_many(self, rows: list | np.ndarray, block: bool = True, timeout: float = 5.0
                 ) -> bool:
        """Write several rows at once (simulated time: fewer crossings, same order)."""
        n = len(rows)
        if n == 0:
            return True
        if n > self.capacity:
            return all(self.put_many(rows[i:i + self.capacity], block, timeout)
                       for i in range(0, n, self.capacity))
        w = int(self.head[0])
        deadline = time.monotonic() + timeout
        while block and w + n - int(self.head[1]) > self.capacity:
            if time.monotonic() > deadline:
                return False
            time.sleep(0.0005)
        i0 = w % self.capacity
        block_rows = np.asarray(rows, dtype=np.float64)
        first = min(n, self.capacity - i0)
        self.rows[i0:i0 + first] = block_rows[:first]
        if first < n:
            self.rows[:n - first] = block_rows[first:]
        self.head[0] = w + n
        return True

    # ---- consumer (session side) ---------------------------------------------------------
    def take(self) -> tuple[np.ndarray, int]:
        """All unread rows (oldest first) and how many were overwritten unread (missed)."""
        w, r = int(self.head[0]), int(self.head[1])
        missed = max(0, w - r - self.capacity)
        r += missed
        n = w - r
        if n <= 0:
            return np.empty((0, self.width)), missed
        i0, i1 = r % self.capacity, w % self.capacity
        if i0 < i1 or n == 0:
            out = self.rows[i0:i1].copy()
        else:
            out = np.concatenate((self.rows[i0:], self.rows[:i1]))
        self.head[1] = w
        return out, missed

    def close(self) -> None:
        del self.head, self.rows
        self.shm.close()
        if self.owner:
            self.shm.unlink()
