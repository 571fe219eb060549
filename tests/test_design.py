"""exotrial-design (issue 32): the plan's seeds, the statistics as exotrial-analyze computes
them, the same power table on 1 and 2 Dask workers, resuming, and a real scheduler and worker
started as separate processes (plain tcp and tls) on 127.0.0.1."""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from exotrial.cli.design import main as design
from exotrial.design.effects import DEFAULT, Effect, parse, study_statistics
from exotrial.design.plan import DesignPlan
from exotrial.sim import population

SHORT = """\
name: short-design
version: "1.0"
description: "Three trials of each condition, short (a design test's sessions)"
task: {trial_duration_s: 10.0, countdown_s: 1.0, rest_s: 1.0}
preferred_velocity: {duration_s: 8.0, discard_initial_s: 3.0}
blocks:
  - {kind: uncoupled, trials: 3}
  - {kind: baseline, trials: 3}
  - {kind: calibration, I_c_start_kgm2: -0.06, I_c_step_kgm2: -0.03, dwell_s: 2.0,
     I_c_limit_kgm2: -0.18, trial_duration_s: 10.0}
  - {kind: assist, trials: 3}
"""
DASK = Path(sys.executable).parent / "dask"


@pytest.fixture(scope="module")
def short(tmp_path_factory):
    p = tmp_path_factory.mktemp("protocol") / "short-design.yaml"
    p.write_text(SHORT)
    return p


def _plan(**kw) -> DesignPlan:
    base = dict(protocol_name="p", protocol_text="x", rig_name="sim", rig_text="y",
                subjects=(4, 6), studies=3, effects=parse(DEFAULT))
    return DesignPlan(**(base | kw))


def test_no_seed_is_used_twice_and_a_study_keeps_its_seeds_when_more_are_asked_for():
    plans = _plan(studies=5).study_plans()
    seeds = [s for p in plans for s in p.seeds]
    assert len(seeds) == len(set(seeds)) == 5 * 10
    assert [len(p.seeds) for p in plans[:2]] == [4, 6]
    assert _plan(studies=3).study_plans() == plans[:6]  # the first three rounds unchanged
    assert min(seeds) == 100_001  # off every seed set the population was tuned or held on


def test_effects_parse_and_refuse_with_what_is_accepted():
    assert parse("t_c:U,A t_c:condition") == (Effect("t_c", "U,A"), Effect("t_c", "condition"))
    with pytest.raises(ValueError, match="unknown measure 'tc'"):
        parse("tc:U,A")
    with pytest.raises(ValueError, match="U,B, B,A, U,A or condition"):
        parse("t_c:A,U")


def test_spread_scale_one_is_the_calibrated_population_and_k_widens_it():
    for seed in (1, 7, 2204):
        assert population.draw(seed, 1.0) == population.draw(seed)
    wide = [population.draw(s, 2.0) for s in range(1, 301)]
    calm = [population.draw(s) for s in range(1, 301)]
    for name in ("cc_share", "K_e", "lead_share"):
        ratio = np.std([getattr(p, name) for p in wide]) / np.std([getattr(p, name)
                                                                   for p in calm])
        assert 1.7 < ratio < 2.1, (name, ratio)
    assert [p.mass_kg for p in wide] == [p.mass_kg for p in calm]  # the body stays as drawn


def test_a_designs_study_statistics_are_exotrial_analyzes(short, tmp_path):
    """The same sessions: the design's per-study numbers equal summary.json's."""
    from exotrial.cli.analyze import main as analyze
    from exotrial.cli.run import main as run
    from exotrial.design.session_task import simulate_session
    from exotrial.design.study_task import trials_table

    assert run(["--protocol", str(short), "--subjects", "3", "--seed", "41", "--jobs", "2",
                "--out", str(tmp_path / "s")]) == 0
    assert analyze([str(tmp_path / "s"), "--out", str(tmp_path / "a")]) == 0
    summ = json.loads((tmp_path / "a" / "summary.json").read_text())["measures"]["t_c"]
    rig = (Path(population.__file__).parents[1] / "bundled/rigs/sim.yaml").read_text()
    effects = parse(DEFAULT)
    sessions = [simulate_session(short.read_text(), rig, s, 1.0, effects) for s in (41, 42, 43)]
    stats = study_statistics(trials_table(sessions), effects)
    for pair, arrow in (("U,B", "U→B"), ("U,A", "U→A"), ("B,A", "B→A")):
        ours, theirs = stats[f"t_c {arrow} (%)"], summ["percentage_variation"][pair]
        assert ours["n"] == theirs["n"] == 3
        assert ours["effect"] == pytest.approx(theirs["mean"], rel=1e-12)
        assert ours["p"] == pytest.approx(theirs["p"], rel=1e-9)
    assert stats["t_c condition (ANOVA)"]["p"] == pytest.approx(summ["anova_p"]["condition"],
                                                                rel=1e-9)


def _design(out: Path, short: Path, *extra: str) -> int:
    return design(["--protocol", str(short), "--subjects", "2,3", "--studies", "1",
                   "--no-paper-interval", "--out", str(out), *extra])


def test_one_and_two_workers_give_the_same_table_and_a_design_resumes(short, tmp_path, capsys):
    assert _design(tmp_path / "w1", short, "--workers", "1") == 0
    assert _design(tmp_path / "w2", short, "--workers", "2") == 0
    one, two = (pd.read_csv(tmp_path / w / "design.csv") for w in ("w1", "w2"))
    assert one.equals(two) and len(one) == 8 and set(one["studies"]) == {1}
    out = capsys.readouterr()
    assert "caveat: How much people differ decides how many are needed" in out.out
    assert "local cluster of 2 worker processes" in out.err
    doc = json.loads((tmp_path / "w2" / "design.json").read_text())
    assert doc["plan"]["sessions"] == 5 and doc["caveat"].startswith("How much people")
    html = (tmp_path / "w2" / "design.html").read_text()
    assert html.index("How sure") < html.index("power_curve.png")  # the caveat above the curve
    assert (tmp_path / "w2" / "power_curve.png").stat().st_size > 10_000
    # more studies into the same folder: the first round is kept, only the second simulated
    assert design(["--protocol", str(short), "--subjects", "2,3", "--studies", "2",
                   "--no-paper-interval", "--out", str(tmp_path / "w2"), "--workers", "2"]) == 0
    assert json.loads((tmp_path / "w2" / "design.json").read_text())["run"][
        "fresh_sessions"] == 5
    table = pd.read_csv(tmp_path / "w2" / "design.csv")
    assert set(table["studies"]) == {2}
    # another population into the same folder is refused, not mixed in
    assert _design(tmp_path / "w2", short, "--spread-scale", "2") == 3
    assert "a study of another design" in capsys.readouterr().err


def test_bad_input_is_refused_before_any_cluster_starts(short, tmp_path, capsys):
    assert _design(tmp_path, short, "--effects", "t_c:X") == 2
    assert design(["--subjects", "1,3", "--out", str(tmp_path)]) == 2
    assert design(["--rig", "can-sim", "--out", str(tmp_path)]) == 2
    assert design(["--scheduler", "tls://127.0.0.1:1", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "unknown test 'X'" in err and "distinct counts of 2 or more" in err
    assert "backend 'can_sim'" in err and "needs --tls-ca-file" in err
    assert not list(tmp_path.iterdir())


def _cluster(tmp_path: Path, env: dict, *tls: str) -> tuple[list, str]:
    """A scheduler and one worker, each its own process, on 127.0.0.1."""
    sf = tmp_path / "scheduler.json"
    procs = [subprocess.Popen([str(DASK), "scheduler", "--host", "127.0.0.1", "--port", "0",
                               "--no-dashboard", "--scheduler-file", str(sf), *tls],
                              env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    for _ in range(300):
        if sf.exists() and sf.stat().st_size:
            break
        time.sleep(0.1)
    address = json.loads(sf.read_text())["address"]
    procs.append(subprocess.Popen([str(DASK), "worker", address, "--nthreads", "1",
                                   "--no-dashboard", "--host", "127.0.0.1", *tls], env=env,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
    return procs, address


def _wait_for_worker(address: str, sec=None) -> None:
    from distributed import Client

    with Client(address, security=sec, timeout="30s") as c:
        c.wait_for_workers(1, timeout=60)


def _stop(procs: list) -> None:
    for p in procs:
        p.terminate()
    for p in procs:
        p.wait(10)


def _design_on_cluster(tmp_path: Path, env: dict, short: Path, cluster_tls: tuple = (),
                       client_tls: tuple = (), sec=None) -> tuple[int, str]:
    """A two-subject design through --scheduler on a cluster started for it: exit code and
    the scheduler's address."""
    procs, address = _cluster(tmp_path, env, *cluster_tls)
    try:
        _wait_for_worker(address, sec)
        code = design(["--protocol", str(short), "--subjects", "2", "--studies", "1",
                       "--no-paper-interval", "--scheduler", address, *client_tls,
                       "--out", str(tmp_path / "o")])
    finally:
        _stop(procs)
    return code, address


def test_a_design_on_a_stock_scheduler_and_nanny_worker_over_tcp(short, tmp_path, capsys):
    """`dask scheduler` and `dask worker` as a lab starts them: the worker under its nanny, a
    daemonic process (sessions run in the task's own process, starting none)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("DASK_")}
    code, address = _design_on_cluster(tmp_path, env, short)
    assert code == 0
    t = pd.read_csv(tmp_path / "o" / "design.csv")
    assert list(t["subjects"]) == [2] * 4 and (t["studies"] == 1).all()
    err = capsys.readouterr().err
    assert f"on {address}" in err and "DAEMON" not in err


def test_a_memory_session_is_the_one_exotrial_run_records(tmp_path):
    """The paper's protocol for one seed: the planner's session, run in this process and
    measured from memory, gives every trial's measures as exotrial-run's session folder
    measured by exotrial-analyze's own functions (the device worker process, HDF5 and back)."""
    from exotrial.analysis.study import measure_session
    from exotrial.design.session_task import KEPT, simulate_session
    from exotrial.protocol import resolve

    proto = resolve("protocols", "sprint-inertia-compensation")
    rig = resolve("rigs", "sim").read_text()
    effects = parse(DEFAULT)
    mem = simulate_session(proto.read_text(), rig, 100_003, 1.0, effects)["rows"]
    from exotrial.cli.run import main as run

    assert run(["--protocol", str(proto), "--seed", "100003", "--subject", "sim100003",
                "--out", str(tmp_path)]) == 0
    folder = next(tmp_path.rglob("session.json")).parent
    keep = (*KEPT, "t_c")
    disk = [{k: r[k] for k in keep} for r in measure_session(folder).rows]
    assert len(mem) == len(disk) >= 26  # the calibration ends where the subject says
    for a, b in zip(mem, disk, strict=True):
        assert a.keys() == b.keys()
        for k in keep:
            assert a[k] == b[k] or (a[k] != a[k] and b[k] != b[k]), (k, a, b)


def test_a_resumed_design_simulates_only_the_sessions_that_had_not_finished(short, tmp_path):
    """A study cut off after two of its three sessions: the rerun simulates one session, and
    the table is the uninterrupted run's."""
    from exotrial.cli.design import build_parser, make_plan
    from exotrial.design.engine import Store

    out = tmp_path / "o"
    argv = ["--protocol", str(short), "--subjects", "3", "--studies", "1", "--workers", "1",
            "--no-paper-interval", "--out", str(out)]
    assert design(argv) == 0
    whole = pd.read_csv(out / "design.csv")
    store = Store(out, make_plan(build_parser().parse_args(argv)))
    (study,) = list((out / "studies").glob("*.json"))
    for session in json.loads(study.read_text())["sessions"][:2]:
        store.save_session(session)
    study.unlink()  # as if Ctrl-C came before the third session finished
    assert design(argv) == 0
    assert json.loads((out / "design.json").read_text())["run"]["fresh_sessions"] == 1
    assert pd.read_csv(out / "design.csv").equals(whole)
    assert not list((out / "sessions").iterdir())  # the study is kept whole: its sessions go


def _certificates(d: Path) -> dict:
    """A CA and one certificate it signed for 127.0.0.1 (openssl), as a lab would make."""
    def ssl(*a):
        subprocess.run(["openssl", *a], check=True, capture_output=True, cwd=d)

    ssl("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", "ca.key", "-out", "ca.pem",
        "-days", "2", "-subj", "/CN=exotrial test CA")
    (d / "ext.cnf").write_text("subjectAltName=IP:127.0.0.1,DNS:localhost\n")
    ssl("req", "-newkey", "rsa:2048", "-nodes", "-keyout", "node.key", "-out", "node.csr",
        "-subj", "/CN=127.0.0.1")
    ssl("x509", "-req", "-in", "node.csr", "-CA", "ca.pem", "-CAkey", "ca.key",
        "-CAcreateserial", "-out", "node.pem", "-days", "2", "-extfile", "ext.cnf")
    return {k: str(d / v) for k, v in (("ca", "ca.pem"), ("cert", "node.pem"),
                                       ("key", "node.key"))}


@pytest.mark.skipif(not any((Path(p) / "openssl").exists()
                            for p in os.environ.get("PATH", "").split(":")),
                    reason="openssl makes the test's certificates")
def test_a_design_on_a_tls_cluster_with_certificates(short, tmp_path):
    from exotrial.design.engine import security

    c = _certificates(tmp_path)
    certs = ("--tls-ca-file", c["ca"], "--tls-cert", c["cert"], "--tls-key", c["key"])
    code, address = _design_on_cluster(tmp_path, dict(os.environ), short,
                                       (*certs, "--protocol", "tls"), certs,
                                       security(c["ca"], c["cert"], c["key"]))
    assert code == 0 and address.startswith("tls://")
    assert (pd.read_csv(tmp_path / "o" / "design.csv")["studies"] == 1).all()


def test_ctrl_c_keeps_the_finished_studies_and_the_same_command_goes_on(short, tmp_path):
    """SIGINT once the first study is kept: exit 130, no worker left, and the rerun simulates
    only the studies that had not finished."""
    import signal

    out = tmp_path / "o"
    cmd = [sys.executable, "-m", "exotrial.cli.design", "--protocol", str(short),
           "--subjects", "2", "--studies", "4", "--workers", "1", "--no-paper-interval",
           "--out", str(out)]
    def own_group():  # as in a terminal: its own process group, SIGINT not ignored (a
        os.setpgrp()  # background job's children inherit it ignored)
        signal.signal(signal.SIGINT, signal.SIG_DFL)

    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         preexec_fn=own_group)
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and not list((out / "studies").glob("*.json")):
        time.sleep(0.2)
    os.killpg(p.pid, signal.SIGINT)  # Ctrl-C reaches the whole group: the Dask workers too
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    lines = [x for x in err.splitlines() if "sessions, " not in x]  # progress lines aside
    assert "Traceback" not in err and len(lines) == 2, err  # what ran, then one line
    assert "what finished is kept under" in lines[-1] and str(out / "studies") in lines[-1]
    kept = len(list((out / "studies").glob("*.json")))
    sessions = len(list((out / "sessions").glob("*.json")))
    assert 1 <= kept < 4
    assert (str(out / "sessions") in lines[-1]) == (sessions > 0)
    assert design(cmd[3:]) == 0
    doc = json.loads((out / "design.json").read_text())
    assert doc["run"]["fresh_sessions"] == 2 * (4 - kept) - sessions
    assert (pd.read_csv(out / "design.csv")["studies"] == 4).all()


def test_a_lost_worker_costs_nothing_but_time(short, tmp_path):
    """A worker process killed mid-design: Dask re-runs its sessions on the others (the nanny
    restarts it) and the table is the one an undisturbed run gives."""
    from exotrial.cli.design import build_parser, make_plan
    from exotrial.design import engine, power

    args = build_parser().parse_args(["--protocol", str(short), "--subjects", "2",
                                      "--studies", "2", "--out", str(tmp_path)])
    plan = make_plan(args)
    killed = []
    import signal

    with engine.cluster(None, 2) as client:
        pids = client.run(os.getpid)

        def on_session(_info):
            if not killed:  # one session done: kill a worker that is busy with the next
                busy = [w for w, tasks in client.processing().items() if tasks]
                killed.append(busy[0])
                os.kill(pids[busy[0]], signal.SIGKILL)

        lost = engine.run(plan, tmp_path / "lost", client, on_session)
    with engine.cluster(None, 1) as client:  # a cluster of its own: nothing cached
        calm = engine.run(plan, tmp_path / "calm", client, lambda _: None)
    assert killed
    assert power.power_table(plan, lost).equals(power.power_table(plan, calm))


def test_two_local_clusters_at_once_with_port_8787_taken():
    """The local cluster listens on no fixed port: with another program on 127.0.0.1:8787
    (Dask's default, which it took before and warned about, failing the tests' warnings-as-
    errors) two clusters start side by side, each serving HTTP on its own ephemeral loopback
    port, and no warning is given."""
    import socket

    from exotrial.design.engine import cluster

    holder = socket.socket()
    try:
        holder.bind(("127.0.0.1", 8787))
        holder.listen()
    except OSError:
        pass  # something else holds it already: the case under test all the same
    try:
        with cluster(None, 1) as a, cluster(None, 1) as b:
            ports = [c.scheduler_info()["services"]["dashboard"] for c in (a, b)]
            hosts = [c.scheduler.address for c in (a, b)]
    finally:
        holder.close()
    assert 8787 not in ports and ports[0] != ports[1]
    assert all(h.startswith("tcp://127.0.0.1:") for h in hosts)


@pytest.mark.parametrize("peer", ["http", "garbage", "silent-close"])
def test_a_scheduler_address_where_something_else_answers_is_one_line(tmp_path, capsys,
                                                                     peer):
    """`--scheduler tcp://127.0.0.1:PORT` where an HTTP server listens (Dask's client had
    waited 9 minutes), where a port sends garbage, or where one closes at once: one line,
    no traceback, within the greeting time, and no design folder."""
    import http.server
    import socket
    import threading

    if peer == "http":
        server = http.server.ThreadingHTTPServer(("127.0.0.1", 0),
                                                 http.server.SimpleHTTPRequestHandler)
        port = server.server_address[1]
        threading.Thread(target=server.serve_forever, daemon=True).start()

        def stop():
            server.shutdown()
            server.server_close()
    else:
        listener = socket.socket()
        listener.bind(("127.0.0.1", 0))
        listener.listen()
        port = listener.getsockname()[1]

        def serve():
            with contextlib.suppress(OSError):
                conn, _ = listener.accept()
                if peer == "garbage":
                    conn.sendall(b"HTTP/1.1 200 OK\r\n\r\n" * 4)
                conn.close()

        threading.Thread(target=serve, daemon=True).start()
        stop = listener.close
    t0 = time.monotonic()
    try:
        code = design(["--subjects", "4", "--studies", "2", "--out", str(tmp_path / "o"),
                       "--scheduler", f"tcp://127.0.0.1:{port}"])
    finally:
        stop()
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 3 and time.monotonic() - t0 < 30
    line = [x for x in err if "no Dask scheduler" in x]
    assert len(line) == 1 and "Traceback" not in "\n".join(err), err
    assert {"http": "said nothing", "garbage": "bytes no Dask scheduler sends",
            "silent-close": "closed the connection"}[peer] in line[0]
    assert not (tmp_path / "o" / "studies").exists()


def test_the_plan_comes_with_the_papers_interval_and_says_how_sure_it_is(short, tmp_path,
                                                                         capsys):
    """By default the design runs the calibrated population and the two spreads that bound
    the paper's 90 % interval of σ (χ², 5 degrees of freedom); the recommendation is a
    sentence with its range and interval, and too few studies are a warning with the number
    that would do."""
    from exotrial.design.interval import paper_sd_interval, spread_bounds, studies_for

    lo, hi = paper_sd_interval("U,B")
    assert lo == pytest.approx(34.9, abs=0.1) and hi == pytest.approx(108.5, abs=0.1)
    assert paper_sd_interval("U,A") == pytest.approx((25.2, 78.3), abs=0.1)
    assert studies_for(0.8) == 77 and studies_for(0.5) > studies_for(0.9)
    out = tmp_path / "o"
    assert design(["--protocol", str(short), "--subjects", "2,3", "--studies", "2",
                   "--effects", "t_c:U,B", "--out", str(out)]) == 0
    table = pd.read_csv(out / "design.csv")
    assert sorted(set(table["spread"])) == sorted({1.0, *spread_bounds()})
    assert (out / f"spread-{spread_bounds()[1]:g}" / "studies").is_dir()
    doc = json.loads((out / "design.json").read_text())
    assert doc["paper_sd_interval_UB"]["low"] == pytest.approx(lo)
    printed = capsys.readouterr().out
    for line in doc["recommendations"] + doc["warnings"]:
        assert line in printed
    if doc["subjects_for_target"]["t_c U→B (%)"]:  # 2 studies: the interval is wide
        assert "plan for" in doc["recommendations"][0]
        assert "95 % interval" in doc["recommendations"][0]
        assert doc["warnings"] and "--studies" in doc["warnings"][0]
    html = (out / "design.html").read_text()
    for words in ("time to zero position error", "UNCOUPLED", "one-sample t-test",
                  "between-subject s.d. of R (pp)", "90% interval is 35 to 108 pp"):
        assert words in html, words


def test_the_typical_draw_check_reduces_studies_to_the_papers_numbers(tmp_path, capsys):
    """python -m exotrial.design.typical: each simulated 6-subject study reduced to the
    numbers the paper reports of its six (§3), and each number's 5th-95th percentiles over
    the studies against the paper's value (the full check: 200 studies, docs/simulation.md)."""
    from exotrial.design import typical

    assert typical.PAPER["R_UB_sd"] == pytest.approx(51.93, abs=0.01)
    assert typical.PAPER["R_UA_sd"] == pytest.approx(37.48, abs=0.01)
    out = tmp_path / "typical.json"
    code = typical.main(["--studies", "2", "--seed", "2_000_001", "--workers", "2",
                         "--out", str(out)])
    doc = json.loads(out.read_text())
    assert len(doc["studies"]) == 2 and len(doc["verdict"]) == len(typical.PAPER)
    for s in doc["studies"]:
        assert -0.2 < s["I_c_mean"] < -0.1 and s["I_c_sd"] > 0
        assert 0 <= s["p_condition"] <= 1 and 0.5 < s["catch_11_10"] < 1.5
        assert 0.0 <= s["caught_min"] <= 1.0
    for r in doc["verdict"]:
        assert r["p5"] <= r["p50"] <= r["p95"] and r["studies"] == 2
        assert r["inside"] == (r["p5"] <= r["paper"] <= r["p95"])
    printed = capsys.readouterr().out
    assert "s.d. of R U→B, pp" in printed and code == (
        0 if all(r["inside"] for r in doc["verdict"])
        and min(s["caught_min"] for s in doc["studies"]) >= typical.CAUGHT_MIN else 1)
