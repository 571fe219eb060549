"""One definition of Omega_h, the cursors, e_x and t_c, streaming and vectorised alike."""

import numpy as np
import pytest

from exotrial.taskmath import SprintTask, cursors, omega_h, time_to_zero_error


def test_rms_of_a_sinusoid_after_one_window():
    dt, f, A = 1e-3, 1.0, 0.5
    t = np.arange(0, 5, dt)
    w = 2 * np.pi * f * A * np.cos(2 * np.pi * f * t)
    Om = omega_h(w, dt, 1.0)
    assert Om[0] < 0.05 * Om[-1]  # history before t=0 is rest
    assert Om[2000:] == pytest.approx(np.sqrt(2) * np.pi * A * f, rel=2e-3)  # Ω = √2 π A f


def test_t_c_of_a_ramp_has_a_closed_form():
    # Omega_h = a t  =>  e_x = Omega_ref t - a t^2 / 2  =>  t_c = 2 Omega_ref / a
    dt, a, Oref = 1e-3, 0.8, 2.0
    t = np.arange(0, 10, dt)
    _, x_ref, x_h, e_x = cursors(a * t, Oref, dt)
    assert time_to_zero_error(t, e_x) == pytest.approx(2 * Oref / a, abs=1e-6)
    assert e_x == pytest.approx(Oref * t - a * t**2 / 2, abs=1e-9)


def test_no_catch_up_is_none():
    dt = 1e-3
    t = np.arange(0, 3, dt)
    assert time_to_zero_error(*cursors(np.full_like(t, 0.5), 1.0, dt)[0::3]) is None
    assert time_to_zero_error(t, np.zeros_like(t)) is None


def test_streaming_equals_vectorised():
    rng = np.random.default_rng(1)
    dt = 1e-3
    t = np.arange(0, 8, dt)
    w = 4 * np.sin(2 * np.pi * 1.1 * t) * (1 - np.exp(-t)) + 0.1 * rng.standard_normal(t.size)
    task = SprintTask(Omega_ref=2.0, window_s=1.0, dt=dt)
    stream = np.array([[task.step(x), task.x_h, task.e_x] for x in w])
    Om = omega_h(w, dt, 1.0)
    tt, _, x_h, e_x = cursors(Om, 2.0, dt)
    np.testing.assert_allclose(stream[:, 0], Om, atol=1e-9)
    np.testing.assert_allclose(stream[:, 1], x_h, atol=1e-9)
    np.testing.assert_allclose(stream[:, 2], e_x, atol=1e-9)
    assert task.t_c is not None
    assert task.t_c == pytest.approx(time_to_zero_error(tt, e_x), abs=1e-9)


def test_the_loops_cursors_and_t_c_equal_the_analysis_on_recorded_trials():
    """Ω_h and the cursors exist twice: streamed by the 1 kHz tick (the recorded channels,
    the file's t_c found on them) and recomputed from the recorded velocity by the analysis
    (omega_h, cursors, time_to_zero_error). On every sprint trial a session recorded, they
    agree."""
    from exotrial.protocol import resolve
    from exotrial.session.setup import memory_session

    runner = memory_session(resolve("protocols", "demo").read_text(),
                            resolve("rigs", "sim").read_text(), "sim3", seed=3)
    runner.run_all()
    sprints = [r for r in runner.s.store.recorded if r.attrs.get("Omega_ref", 0) > 0]
    assert len(sprints) >= 5
    for rec in sprints:
        ch, a = rec.arrays, rec.attrs
        dt, window = float(a["dt"]), float(a["rms_window_s"])
        Om = omega_h(ch["omega"], dt, window)
        t, x_ref, x_h, e_x = cursors(Om, float(a["Omega_ref"]), dt)
        np.testing.assert_allclose(ch["Omega_h"], Om, atol=1e-9)
        np.testing.assert_allclose(ch["x_h"], x_h, atol=1e-9)
        np.testing.assert_allclose(ch["e_x"], e_x, atol=1e-9)
        np.testing.assert_allclose(ch["t"], t, atol=1e-12)
        t_c = time_to_zero_error(t, e_x)
        assert (t_c is None) == np.isnan(a["t_c"])
        if t_c is not None:
            assert a["t_c"] == pytest.approx(t_c, abs=1e-9)
