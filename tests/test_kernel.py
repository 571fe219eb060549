"""One source, compiled and interpreted; the real rig's Python tick and the compiled loop agree.

Equality here is exact (``==`` on every float), not a tolerance: the compiled code is the same
arithmetic in the same order, so any difference is a bug in one of the two.
"""

from __future__ import annotations

import math
import sys
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest

from exotrial import taskmath
from exotrial.control.controller import Controller, Ctl
from exotrial.control.params import ControllerParams, DriveModel
from exotrial.device import safety as sf
from exotrial.device.client import DeviceClient
from exotrial.device.fast_trial import FastTrial, eligible, warm
from exotrial.device.safety import Safety, SafetyLimits
from exotrial.device.trial import CH, TrialLoop, TrialSpec
from exotrial.device.worker import WorkerConfig
from exotrial.kernel import checks as kl
from exotrial.kernel import from_python
from exotrial.sim import loop as sim_loop
from exotrial.sim import population
from exotrial.sim.rig import SimRig
from exotrial.sim.truth import PlantTruth

ASSIST_CATCH = TrialSpec(15.0, True, True, ((0.0, -0.14), (6.0, 0.0), (9.0, -0.14)), 2.4, 1.0)
BASELINE = TrialSpec(8.0, True, True, ((0.0, 0.0),), 2.2, 1.0)
UNCOUPLED = TrialSpec(8.0, False, True, ((0.0, 0.0),), 2.0, 1.0)
FREE_SWING = TrialSpec(6.0, True, False, ((0.0, 0.0),), 0.0, 1.0)
CALIBRATION = TrialSpec(30.0, True, True, tuple((2.0 * i, -0.02 * i) for i in range(15)), 2.4,
                        1.0)


def _pair(seed: int = 4, limits: SafetyLimits | None = None, spec: TrialSpec = ASSIST_CATCH):
    """Two identical simulated worlds: one for the plain loop, one for the compiled one."""
    worlds = []
    for _ in range(2):
        rig = SimRig(PlantTruth(), population.draw(seed), 1e-3, seed)
        ctl = Controller(DriveModel(), ControllerParams())
        worlds.append((rig, ctl, Safety(limits or SafetyLimits(), 1e-3)))
    return worlds


def _loops(worlds, spec):
    return [TrialLoop(spec, rig, ctl, safety, 1e-3) for rig, ctl, safety in worlds]


def _plain(loop: TrialLoop, until: int | None = None) -> np.ndarray:
    rows = []
    while not loop.done and (until is None or loop.k < until):
        rows.append(loop.tick())
        if loop.safety.tripped is not None:
            break
    return np.array(rows).reshape(-1, len(CH))


def _same_state(a: TrialLoop, b: TrialLoop) -> None:
    """Everything the trial leaves behind is the same in the two worlds."""
    assert (a.k, a.t, a.I_c, a.theta_imu, a.events, a.fresh) == (b.k, b.t, b.I_c, b.theta_imu,
                                                                  b.events, b.fresh)
    ta, tb = a.task, b.task
    assert np.array_equal(ta.ts, tb.ts, equal_nan=True) and np.array_equal(ta.buf, tb.buf)
    sa, sb = a.safety, b.safety
    assert (sa.flags, sa.peak_energy_J, sa.peak_osc_Nm) == (
        sb.flags, sb.peak_energy_J, sb.peak_osc_Nm)
    assert np.array_equal(sa.f, sb.f, equal_nan=True) and np.array_equal(sa.ebuf, sb.ebuf)
    assert (sa.tripped is None) == (sb.tripped is None)
    if sa.tripped is not None:
        assert (sa.tripped.code, sa.tripped.t, sa.tripped.values, sa.tripped.detail) == (
            sb.tripped.code, sb.tripped.t, sb.tripped.values, sb.tripped.detail)
        assert str(sa.tripped) == str(sb.tripped)
    pa, pb = a.plausibility, b.plausibility
    assert (pa.peak_imu, pa.peak_torque, pa.over) == (pb.peak_imu, pb.peak_torque, pb.over)
    assert np.array_equal(pa.p, pb.p) and np.array_equal(pa.plp, pb.plp)
    ra, rb = a.rig, b.rig
    assert np.array_equal(a.L, b.L) and np.array_equal(ra.r, rb.r)
    assert np.array_equal(ra.mech.m, rb.mech.m)
    assert np.array_equal(ra.subject.s, rb.subject.s)
    assert np.array_equal(ra.subject.vis, rb.subject.vis)
    assert ra.rng() == rb.rng() and ra.subject.rng() == rb.subject.rng()  # noise carries on
    assert np.array_equal(a.ctl.c, b.ctl.c) and np.array_equal(a.ctl.adm.a, b.ctl.adm.a)
    assert np.array_equal(a.ctl.lp.a, b.ctl.lp.a)


def test_the_controller_step_compiled_equals_it_interpreted(monkeypatch):
    """One source: the controller's compiled step against the same functions run by the
    interpreter (their ``py_func``, each calling the others' ``py_func``), over 20 000 ticks
    with I_c switches, lost angles and saturation (the anti-windup path)."""
    from exotrial.control import admittance, controller

    rng = np.random.default_rng(7)
    comp = Controller(DriveModel(), ControllerParams(), tau_max=3.0)  # low: it saturates
    ref = Controller(DriveModel(), ControllerParams(), tau_max=3.0)
    comp.step(0.0, 0.0, 0.0)  # compiled before the interpreter's names are put in
    comp.reset(0.0)
    for mod, name in ((controller, "correct"), (controller, "predict"),
                      (controller, "resync"), (controller, "lowpass_step"),
                      (controller, "admittance_step"), (admittance, "admittance_step"),
                      (controller, "step"), (controller, "saturate"), (controller, "sent")):
        monkeypatch.setattr(mod, name, getattr(mod, name).py_func)
    interpreted = controller.step_alone.py_func
    saturated = 0
    for k in range(20000):
        if k % 2500 == 0:
            comp.I_c = ref.I_c = -0.2 * rng.random()
        th = None if k % 97 == 0 else float(0.6 * math.sin(k * 3e-3) + 1e-4 * rng.normal())
        tau_s, acc = float(2.0 * rng.normal()), float(8.0 * rng.normal())
        a = comp.step(th, tau_s, acc)
        b = interpreted(ref.arrays, 0.0 if th is None else th, th is not None, tau_s, acc)
        assert a == b, k
        saturated += abs(a) == 3.0
    assert saturated > 100  # the anti-windup path was exercised
    assert np.array_equal(comp.c, ref.c) and np.array_equal(comp.adm.a, ref.adm.a)
    assert np.array_equal(comp.lp.a, ref.lp.a)


def test_the_controllers_view_reads_and_writes_its_arrays():
    ctl = Controller(DriveModel(), ControllerParams())
    ctl.reset(0.3, 0.1, 0.2)
    assert (ctl.theta_hat, ctl.omega_hat, ctl.adm.theta, ctl.adm.omega) == (0.3, 0.1, 0.3, 0.1)
    ctl.I_c = -0.14
    assert ctl.c[Ctl.I_c] == -0.14
    tau = ctl.step(0.3, 0.0, 1.0)
    assert tau == ctl.tau_cmd and ctl.tau_ic == pytest.approx(0.14 * ctl.a_f)
    assert ctl.lp.a.shape[1] == 7 and ctl.c.shape == (len(Ctl),)


@pytest.mark.parametrize("spec", [ASSIST_CATCH, BASELINE, UNCOUPLED, FREE_SWING],
                         ids=["assist-catch", "baseline", "uncoupled", "free-swing"])
def test_compiled_trial_equals_the_plain_loop_sample_for_sample(spec):
    worlds = _pair()
    for trial in range(2):  # the second trial starts from what the first left (co-contraction)
        a, b = _loops(worlds, spec)
        rows_a = _plain(a)
        fast = FastTrial.attach(b)
        assert fast is not None
        rows_b = fast.run(b.n).copy()
        assert rows_a.shape == rows_b.shape == (a.n, len(CH))
        assert np.array_equal(rows_a, rows_b), np.argwhere(rows_a != rows_b)[:5]
        _same_state(a, b)
        if spec is ASSIST_CATCH:  # the t_c branch was exercised: the subject caught up
            assert a.task.t_c is not None, trial


def test_chunks_commands_and_a_mid_trial_change_equal_the_plain_loop():
    """The worker runs in chunks and handles commands between them: an operator's I_c switch
    at a chunk boundary and the strap coming off mid-trial (the plant changed from outside)."""
    worlds = _pair(seed=3)
    spec = TrialSpec(20.0, True, True, ((0.0, -0.14),), 2.4, 1.0)
    a, b = _loops(worlds, spec)
    fast = FastTrial(b)
    rows_a, rows_b = [], []
    for k_stop, change in ((3000, "set_ic"), (5000, "strap_off")):
        rows_a.append(_plain(a, k_stop))
        while fast.k < k_stop:
            rows_b.append(fast.run(min(k_stop, fast.k + 700)).copy())
        for loop in (a, b):
            if change == "set_ic":
                loop.I_c = -0.16
                loop.events.append((loop.k, "I_c", loop.I_c))
            else:
                loop.rig.strap_off()
    rows_a.append(_plain(a))  # the arm alone under ASSIST runs away and trips
    while fast.k < b.n and not fast.tripped:
        rows_b.append(fast.run(fast.k + 700).copy())  # past the end: stops at the end
    assert b.safety.tripped is not None and b.safety.tripped.code in (
        sf.ANGLE_HARD, sf.ENERGY, sf.OSCILLATION, sf.VELOCITY, sf.SENSOR)
    assert np.array_equal(np.vstack(rows_a), np.vstack(rows_b))
    _same_state(a, b)
    # a controlled end after the trip: one more tick commanding zero
    a.safety.hold_zero = True
    b.safety.hold_zero = True  # the compiled run shares b's safety state
    last_a = a.tick()
    last_b = fast.run(fast.k + 1)[0]
    assert last_a[CH["tau_cmd"]] == 0.0 and np.array_equal(np.array(last_a), last_b)


@pytest.mark.parametrize("limits, code", [
    (SafetyLimits(energy_budget_J=2.0), sf.ENERGY),
    (SafetyLimits(velocity_limit=1.5), sf.VELOCITY),
    (SafetyLimits(imu_disagree_max=0.05, plausible_for_s=0.05), sf.SENSOR_IMPLAUSIBLE),
    (SafetyLimits(torque_max_age_s=-1.0), sf.SENSOR_STALE),
], ids=["energy", "velocity", "implausible", "stale"])
def test_compiled_trips_equal_the_plain_loop(limits, code):
    a, b = _loops(_pair(limits=limits), ASSIST_CATCH)
    rows_a = _plain(a)
    fast = FastTrial(b)
    rows_b = fast.run(b.n).copy()
    assert a.safety.tripped is not None and a.safety.tripped.code == code
    assert np.array_equal(rows_a, rows_b)
    _same_state(a, b)


def test_difficulty_stops_where_the_plain_worker_looks():
    """Calibration: the compiled run stops at the first multiple of 50 ticks after the
    subject's report, the tick at which the plain worker (looking every 50) would stop."""
    a, b = _loops(_pair(seed=2), CALIBRATION)
    rows_a = []
    while not a.done:
        rows_a.append(a.tick())
        if a.k % 50 == 0 and a.rig.difficulty:
            break
    fast = FastTrial(b)
    rows_b = fast.run(b.n, stop_every=50).copy()
    assert a.rig.difficulty and b.rig.difficulty and fast.difficulty
    assert a.k < a.n and a.k % 50 == 0
    assert np.array_equal(np.array(rows_a), rows_b)
    _same_state(a, b)


def test_only_the_simulated_rig_itself_runs_compiled():
    from exotrial.device.backend import RigWrapper

    rig = SimRig(PlantTruth(), population.draw(1), 1e-3, 1)
    ctl = Controller(DriveModel(), ControllerParams())
    assert eligible(TrialLoop(BASELINE, rig, ctl, Safety(SafetyLimits(), 1e-3), 1e-3))
    wrapped = RigWrapper(rig)  # a fault injected in Python around it: the plain loop
    assert not eligible(TrialLoop(BASELINE, wrapped, ctl, Safety(SafetyLimits(), 1e-3), 1e-3))


@pytest.mark.parametrize("fault", ["drop_imu", "drop_torque", "drift_imu", "drift_torque",
                                   "excitation"])
def test_injected_sensor_faults_and_an_excitation_run_compiled_as_the_plain_loop(fault):
    """A sensor going silent or drifting, and a commissioning excitation, are parameters of
    the one compiled read and tick: both loops give the same samples and the same trip."""
    worlds = _pair(seed=5)
    spec = BASELINE
    if fault == "excitation":
        spec = TrialSpec(3.0, True, False, ((0.0, 0.0),), 0.0, 1.0,
                         excitation=tuple(0.5 * math.sin(k * 0.01) for k in range(2500)))
    for rig, _, _ in worlds:
        if fault.startswith("drop"):
            setattr(rig, f"{fault}_at", 2.0)
        elif fault.startswith("drift"):
            rig.inject_drift(fault.split("_")[1], 1.0, 3.0)
    a, b = _loops(worlds, spec)
    rows_a = _plain(a)
    fast = FastTrial.attach(b)
    assert fast is not None
    rows_b = fast.run(b.n).copy()
    assert np.array_equal(rows_a, rows_b)
    _same_state(a, b)
    if fault.startswith("drop"):
        assert a.safety.tripped is not None and a.safety.tripped.code == sf.SENSOR_STALE


def test_fsum_equals_math_fsum():
    rng = np.random.default_rng(3)
    cases = [rng.random(1000) ** 2, (rng.standard_normal(1000) * 1e3) ** 2,
             np.array([1e-16, 1.0, 1e16] * 5), np.array([1e300, 1e300, -1e300, 3.0]),
             np.zeros(10), np.array([0.1] * 10), np.concatenate([[1e20], rng.random(999), [-1e20]])]
    for x in cases:
        assert taskmath.fsum(x, len(x)) == math.fsum(x.tolist())


def test_warm_leaves_nothing_to_compile():
    """After warm() (a worker's start), a trial and the real-time controller calls add no
    compiled signature: nothing compiles inside a trial."""
    from exotrial.control import controller as kc

    warm()
    from exotrial.sim import rig as sim_rig

    # (not taskmath.fsum: called only inside compiled code, it has no signature of its own
    # when its callers were loaded from the cache, and the test failed when run alone)
    dispatchers = (sim_loop.run, from_python.tick_from_python, kc.step_from_python,
                   kc.correct, kc.predict, kc.resync, sim_rig.read, sim_rig.ages,
                   sim_rig.write, sim_rig.show, sim_rig.advance)
    before = [len(d.signatures) for d in dispatchers]
    assert all(before)
    a, b = _loops(_pair(), BASELINE)
    FastTrial(b).run(b.n)
    a.tick(0.0011)  # the real rig's path, a real period
    b.ctl.step(np.float64(0.1), 1, np.float32(0.5))  # the types a backend might hand over
    b.ctl.step(None, 0.0, 0.0)
    b.ctl.correct(0)
    b.ctl.predict(np.float64(0.0), 0)
    assert [len(d.signatures) for d in dispatchers] == before


def _worker_run(compiled: bool) -> list[tuple[np.ndarray, dict]]:
    cfg = WorkerConfig(DriveModel().model_dump(), ControllerParams().model_dump(),
                       asdict(SafetyLimits()), seed=6, compiled=compiled)
    client = DeviceClient(cfg)
    try:
        out = [client.run_trial(spec) for spec in (UNCOUPLED, BASELINE, ASSIST_CATCH)]
        out.append(client.run_trial(CALIBRATION, calibrating=True))
        out.append(client.run_trial(ASSIST_CATCH))
    finally:
        client.close()
    return out


def test_worker_compiled_equals_worker_plain():
    """The same session of trials through the worker process, compiled and plain: the same
    samples, the same end of each trial (calibration stops at the same tick)."""
    plain, compiled = _worker_run(False), _worker_run(True)
    keys = ("n", "done", "difficulty", "t_end", "fault", "events", "fresh", "missed_samples")
    for (da, ia), (db, ib) in zip(plain, compiled, strict=True):
        assert np.array_equal(da, db)
        assert {k: getattr(ia, k) for k in keys} == {k: getattr(ib, k) for k in keys}
    assert plain[3][1].difficulty and not plain[3][1].done  # calibration: a report


def test_the_compiled_loop_is_cached_in_its_folder_and_a_cold_one_is_announced(
        monkeypatch, tmp_path):
    from exotrial.jit import cache

    warm()
    assert cache.compiled_already() and cache.first_run_notice() == ""
    index = list(cache.cache_dir().rglob("*.nbi"))
    assert any("loop" in p.name for p in index) and any("controller" in p.name for p in index)
    monkeypatch.setattr(cache, "cache_dir", lambda: tmp_path)  # a machine that never ran it
    assert not cache.compiled_already()
    assert "compiling the 1 kHz loop" in cache.first_run_notice() and str(tmp_path) in \
        cache.first_run_notice()


def test_a_compile_under_way_is_still_announced_with_its_progress(monkeypatch, tmp_path):
    """numba writes each function's index as it compiles it: the forkserver's compile had
    written its first ones ~3 s in, and the GUI, asking then, announced nothing of the minute
    that followed. Only the stamp a finished warm-up writes means compiled."""
    import time

    from exotrial.jit import cache

    monkeypatch.setattr(cache, "cache_dir", lambda: tmp_path)
    for name in ("loop.run-305.py311.nbi", "controller.step-126.py311.nbi"):
        (tmp_path / name).write_bytes(b"")  # a compile two functions in
    assert not cache.compiled_already() and "compiling" in cache.first_run_notice()
    line, percent = cache.compile_progress(time.monotonic() - 12.0)
    assert "2 functions so far, 12 s" in line and 0 < percent <= 95
    cache.mark_compiled()
    assert cache.compiled_already() and cache.first_run_notice() == ""
    assert cache.compile_progress(time.monotonic())[1] == 100


def test_kernels_of_other_versions_unused_for_30_days_are_removed(tmp_path):
    import os
    import time

    from exotrial.jit import cache

    keep, recent, stale = (tmp_path / f"kernels-{n}" for n in ("now", "recent", "stale"))
    for d in (keep, recent, stale):
        d.mkdir()
    month_ago = time.time() - 31 * 86400
    os.utime(stale, (month_ago, month_ago))
    cache._prune(keep)
    assert keep.exists() and recent.exists() and not stale.exists()


def test_an_edit_to_a_constant_the_kernels_compile_in_changes_their_folder(monkeypatch, tmp_path):
    """numba compiles imported constants into the kernels: an edit to the module they come
    from (e.g. the subject's learning bounds) must not load a kernel built with the old ones."""
    import re

    from exotrial.jit import cache

    pkg = Path(cache.__file__).parent.parent
    kernels = {str(p.relative_to(pkg)) for p in cache.kernel_modules()}
    assert {"control/controller.py", "control/admittance.py", "kernel/tick.py",
            "kernel/checks.py", "kernel/schedule.py", "sim/loop.py", "taskmath.py",
            "sim/plant.py", "sim/rig.py", "sim/subject.py", "sim/noise.py"} <= kernels
    imported = set()
    for f in cache.kernel_modules():
        for dots, mod, names in re.findall(r"^from (\.+)([\w.]*) import \(?([\w, ]*)",
                                           f.read_text(), re.M):
            base = f.parents[len(dots) - 1] / mod.replace(".", "/")
            if base.is_dir():  # modules of a package
                imported |= {str((base / n.split()[0]).relative_to(pkg)) + ".py"
                             for n in names.split(",") if n.strip()}
            else:
                imported.add(str(base.relative_to(pkg)) + ".py")
    hashed = {str(p.relative_to(pkg)) for p in cache._CONSTANTS_FROM} | kernels
    classes = {"control/design.py", "control/params.py", "jit/compiler.py", "sim/person.py",
               "sim/truth.py", "control/imu_geometry.py"}  # read by the views, not compiled in
    assert imported - classes <= hashed, imported - classes - hashed
    assert {"trips.py", "channels.py"} <= imported  # the leaves the kernels compile in
    assert all(p.exists() for p in cache._CONSTANTS_FROM)
    consts = tmp_path / "subject.py"
    consts.write_text("LEARN_FROM = 0.05\n")
    monkeypatch.setattr(cache, "_CONSTANTS_FROM", (consts,))
    monkeypatch.setenv("EXOTRIAL_CACHE_DIR", str(tmp_path / "cache"))
    before = cache.cache_dir.__wrapped__()
    consts.write_text("LEARN_FROM = 0.02\n")
    assert cache.cache_dir.__wrapped__() != before


#: the plain loop (the real rig's path) on two trials: the default limits, then a velocity limit
#: a sprint crosses; run here compiled and in a subprocess with numba's JIT off
_PLAIN_RUN = """
import numpy as np
from exotrial.control.controller import Controller
from exotrial.control.params import ControllerParams, DriveModel
from exotrial.device.safety import Safety, SafetyLimits
from exotrial.device.trial import TrialLoop, TrialSpec
from exotrial.sim import population
from exotrial.sim.rig import SimRig
from exotrial.sim.truth import PlantTruth


def plain_run():
    rows, trips = [], []
    for v_lim in (12.0, 2.0):
        spec = TrialSpec(4.0, True, True, ((0.0, -0.14),), 2.4, 1.0)
        rig = SimRig(PlantTruth(), population.draw(4), 1e-3, 4)
        loop = TrialLoop(spec, rig, Controller(DriveModel(), ControllerParams()),
                         Safety(SafetyLimits(velocity_limit=v_lim), 1e-3), 1e-3)
        while not loop.done and loop.safety.tripped is None:
            rows.append(loop.tick())
        trips.append(str(loop.safety.tripped))
    return np.array(rows), trips
"""
_INTERPRETED = _PLAIN_RUN + """
import sys
from exotrial.kernel import checks as kl

assert not hasattr(kl.safety_check, "py_func"), "numba is compiling: NUMBA_DISABLE_JIT unset"
rows, trips = plain_run()
np.save(sys.argv[1], rows)
print("|".join(trips))
"""


def test_the_real_rigs_checks_are_the_compiled_functions_and_equal_them_interpreted(tmp_path):
    """One source: the plain loop (the real rig's path) calls the compiled safety and
    plausibility; run with NUMBA_DISABLE_JIT=1 the same functions, interpreted, give the same
    samples and the same trip, so the test checks numba's translation, not a transcription."""
    import os
    import subprocess
    import sys

    assert hasattr(kl.safety_check, "py_func") and hasattr(kl.cross_check, "py_func")
    out = tmp_path / "rows.npy"
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1"}
    run = subprocess.run([sys.executable, "-c", _INTERPRETED, str(out)], env=env,
                         capture_output=True, text=True, timeout=300, check=True)
    ns: dict = {}
    exec(_PLAIN_RUN, ns)  # the same code, here with numba compiling
    rows, trips = ns["plain_run"]()
    assert "velocity limit" in trips[1] and trips[0] == "None"
    assert run.stdout.strip() == "|".join(trips)
    assert np.array_equal(np.load(out), rows, equal_nan=True)


# ---- the first compile split over two processes (device.compile_ahead) ---------------------
@pytest.fixture
def first_compile(monkeypatch):
    """warm() as on a machine that never compiled the kernels, with two cores: the helpers it
    starts recorded (the kernels themselves load from this machine's cache)."""
    from exotrial.device import compile_ahead

    monkeypatch.setattr(compile_ahead, "compiled_already", lambda: False)
    monkeypatch.setattr(compile_ahead, "_cores", lambda: 2)
    started = []
    real_start = compile_ahead.start

    def start():
        helper = real_start()
        started.append(helper)
        return helper
    monkeypatch.setattr(compile_ahead, "start", start)
    return compile_ahead, started


def test_a_first_compile_starts_a_helper_and_no_process_outlives_the_warm_up(first_compile):
    compile_ahead, started = first_compile
    assert warm() >= 0
    (helper,) = started
    assert helper is not None and helper.args == compile_ahead.COMMAND
    assert helper.returncode is not None  # reaped: done, or stopped once the worker was


def test_the_helper_runs_the_real_rigs_path_from_an_installed_package(tmp_path):
    """From another folder, as the worker starts it: it imports the package and exits 0."""
    import subprocess

    from exotrial.device import compile_ahead

    done = subprocess.run(compile_ahead.COMMAND, cwd=tmp_path, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr


@pytest.mark.parametrize("command", [("/nonexistent/python",),
                                     (sys.executable, "-c", "raise SystemExit(3)"),
                                     (sys.executable, "-c", "import time; time.sleep(60)")],
                         ids=["cannot start", "fails", "hangs"])
def test_a_helper_that_cannot_help_costs_the_warm_up_nothing(first_compile, monkeypatch,
                                                             command):
    """The helper is a head start only: whatever it does, the worker warms up whole (every
    kernel it runs compiled or loaded by itself) and leaves no process behind."""
    from exotrial.jit import cache

    compile_ahead, started = first_compile
    monkeypatch.setattr(compile_ahead, "COMMAND", command)
    monkeypatch.setattr(compile_ahead, "FINISH_WAIT_S", 0.2)
    assert warm() >= 0 and cache.compiled_already()
    (helper,) = started
    if command[0] == "/nonexistent/python":
        assert helper is None
    else:
        assert helper.returncode is not None
        assert helper.returncode == (3 if "SystemExit" in command[-1] else -9)


def test_one_core_starts_no_helper(monkeypatch):
    from exotrial.device import compile_ahead

    monkeypatch.setattr(compile_ahead, "compiled_already", lambda: False)
    monkeypatch.setattr(compile_ahead, "_cores", lambda: 1)
    assert compile_ahead.start() is None
