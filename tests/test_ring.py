"""The shared-memory sample ring: order, wrap-around, and a slow reader told what it missed."""

import numpy as np

from exotrial.device.ring import SampleRing


def test_rows_in_order_across_wraps():
    r = SampleRing(3, capacity=8)
    try:
        got = []
        for k in range(30):
            r.put((k, 2 * k, 3 * k))
            if k % 5 == 4:
                rows, missed = r.take()
                assert missed == 0
                got += rows[:, 0].tolist()
        rows, _ = r.take()
        got += rows[:, 0].tolist()
        assert got == list(range(30))
        r.put_many([(k, 0, 0) for k in range(30, 36)])
        rows, _ = r.take()
        assert rows[:, 0].tolist() == list(range(30, 36))
    finally:
        r.close()


def test_slow_reader_is_told_how_many_it_missed():
    r = SampleRing(2, capacity=16)
    try:
        for k in range(40):  # real time: the writer never waits
            r.put((k, 0))
        rows, missed = r.take()
        assert missed == 24 and rows[:, 0].tolist() == list(range(24, 40))
    finally:
        r.close()


def test_back_pressure_in_simulated_time():
    r = SampleRing(1, capacity=4)
    try:
        assert r.put_many([(k,) for k in range(4)])
        assert not r.put_many([(9,)], timeout=0.05)  # full and nobody reads: it waits, then says so
        rows, missed = r.take()
        assert missed == 0 and np.all(rows[:, 0] == np.arange(4))
    finally:
        r.close()
