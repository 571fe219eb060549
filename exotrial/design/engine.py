"""A design's studies on Dask: every session a task, every study's reduction a task that
depends on its sessions (so only measures and statistics travel), each finished study kept
under ``OUT/studies`` as it arrives: an interrupted design resumes from what finished.

The cluster: by default a ``LocalCluster`` of one single-threaded worker process per core,
listening on 127.0.0.1 only, its HTTP server on an ephemeral loopback port with no dashboard;
or an existing scheduler (``tcp://`` on a trusted network only; ``tls://`` with certificates,
:func:`security`)."""

from __future__ import annotations

import contextlib
import json
import os
from collections.abc import Callable, Iterator
from pathlib import Path

from ..analysis.study import json_safe
from .effects import study_statistics
from .plan import DesignPlan, StudyPlan
from .session_task import simulate_session
from .study_task import reduce_study, trials_table

#: where the local cluster's scheduler serves HTTP (Dask always starts that server; with no
#: address it takes 8787, warning "port in use" when a second design or another program holds
#: it): an ephemeral port on loopback, with no dashboard on it
LOOPBACK_ANY_PORT = "127.0.0.1:0"


class DesignError(RuntimeError):
    """A design that cannot run as asked (a cluster that cannot be reached, a worker without
    exotrial or with another version of it, results under --out from another design)."""


def security(ca_file: str | None, cert: str | None, key: str | None):
    """``distributed.security.Security`` for a ``tls://`` scheduler: the CA that signed the
    cluster's certificates and this client's certificate and key, encryption required."""
    from distributed.security import Security

    if not (ca_file and cert):
        raise DesignError("a tls:// scheduler needs --tls-ca-file and --tls-cert (and "
                          "--tls-key unless the key is in the certificate file)")
    for f in (ca_file, cert, key):
        if f and not Path(f).is_file():
            raise DesignError(f"no such file: {f}")
    return Security(tls_ca_file=ca_file, tls_client_cert=cert, tls_client_key=key,
                    require_encryption=True)


GREETING_S = 5.0  # a Dask scheduler sends its handshake as soon as it accepts a connection
MAX_GREETING = 1 << 24  # ... a message of a few hundred bytes: 16 MiB is nobody's greeting


def not_a_scheduler(address: str, timeout: float = GREETING_S) -> str:
    """Why what listens at a ``tcp://`` address is not a Dask scheduler ("" when it greets as
    one, or for other schemes, which their own handshake checks). Dask's client, connected to
    an HTTP server, waits for ever for a reply that never comes (9 minutes seen), and reads
    garbage as a message of exabytes: a scheduler greets at once with its handshake, whose
    first 8 bytes are its small length (distributed.comm.tcp)."""
    import socket
    import struct

    if not address.startswith("tcp://"):
        return ""
    host, _, port = address[len("tcp://"):].rpartition(":")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout) as s:
            s.settimeout(timeout)
            head = b""
            while len(head) < 8:
                chunk = s.recv(8 - len(head))
                if not chunk:
                    return "it closed the connection without a word"
                head += chunk
    except ValueError:
        return "the address has no port (tcp://HOST:PORT)"
    except TimeoutError:
        return (f"something accepted the connection but said nothing in {timeout:g} s (a "
                "Dask scheduler greets at once: is this another service's port?)")
    except OSError as e:
        return f"cannot connect ({e.strerror or e})"
    (length,) = struct.unpack("<Q", head)
    if not 0 < length < MAX_GREETING:
        return f"it answered with bytes no Dask scheduler sends ({head!r})"
    return ""


@contextlib.contextmanager
def cluster(scheduler: str | None, workers: int, sec=None) -> Iterator:
    """A connected ``distributed.Client``: to ``scheduler``, or to a new local cluster."""
    import dask
    from distributed import Client, LocalCluster

    if scheduler:
        why = not_a_scheduler(scheduler)
        if why:
            raise DesignError(f"no Dask scheduler at {scheduler}: {why}")
        try:
            client = Client(scheduler, security=sec, timeout="20s")
        except Exception as e:  # noqa: BLE001 - refused, timed out, or something else answered
            # (a proxy's reply read as a Dask message can even ask for exabytes)
            raise DesignError(f"cannot reach a Dask scheduler at {scheduler}: "
                              f"{type(e).__name__}: {str(e)[:200]}") from None
        try:
            yield client
        finally:
            client.close()
        return
    # Ctrl-C is the client's to handle, not each cluster process's
    quiet = ["exotrial.design.quiet_workers"]
    with dask.config.set({"distributed.worker.preload": quiet}), \
            LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                         host="127.0.0.1", dashboard_address=LOOPBACK_ANY_PORT,
                         scheduler_kwargs={"dashboard": False},
                         # CRITICAL: a worker's heartbeat racing the cluster's close on a
                         # loaded machine logs an ERROR with a traceback; a task's own
                         # failure reaches the client through its future, never the log
                         silence_logs=50) as local, Client(local) as client:
        yield client


def check_workers(client, commit: str) -> dict:
    """Every worker has exotrial, of this client's commit (other code, other numbers)."""
    info = client.run(_worker_software)
    if not info:
        raise DesignError("the Dask cluster has no workers")
    other = {w: s for w, s in info.items() if s.get("commit") != commit}
    if other:
        w, s = next(iter(other.items()))
        raise DesignError(f"worker {w} runs exotrial {s.get('commit') or s.get('error')}, "
                          f"this client {commit}: install the same exotrial on every worker")
    return info


def _worker_software() -> dict:
    try:
        from exotrial.provenance import software
    except ImportError as e:
        return {"error": f"no exotrial ({e})"}
    return {"commit": software()["commit"], "pid": os.getpid()}


class Store:
    """``OUT/studies/<key>.json``, one per finished study, and ``OUT/sessions/<seed>.json``,
    one per finished session of a study not yet finished, each written atomically: a resumed
    design simulates neither again."""

    def __init__(self, out: Path, plan: DesignPlan):
        self.dir = Path(out) / "studies"
        self.dir.mkdir(parents=True, exist_ok=True)
        self.sessions = Path(out) / "sessions"
        self.plan = plan
        self.fingerprint = plan.simulation_fingerprint()

    def load_session(self, seed: int) -> dict | None:
        """A finished session of this design (None: not finished, or cut off mid-write)."""
        f = self.sessions / f"{seed}.json"
        try:
            rec = json.loads(f.read_text())
        except (OSError, ValueError):
            return None
        if rec.get("fingerprint") != self.fingerprint:
            raise DesignError(f"{f}: a session of another design (protocol, rig, spread or "
                              "software differ): give a new --out, or remove that folder")
        return rec["session"]

    def save_session(self, session: dict) -> None:
        self.sessions.mkdir(exist_ok=True)
        _write_atomic(self.sessions / f"{session['seed']}.json",
                      {"fingerprint": self.fingerprint, "session": session})

    def forget_sessions(self, seeds: tuple[int, ...]) -> None:
        """A study is kept whole: its sessions' own files go."""
        for seed in seeds:
            (self.sessions / f"{seed}.json").unlink(missing_ok=True)

    def load(self, sp: StudyPlan) -> dict | None:
        f = self.dir / f"{sp.key}.json"
        try:
            rec = json.loads(f.read_text())
        except (OSError, ValueError):
            return None  # not finished (or cut off mid-write: run again)
        if rec.get("fingerprint") != self.fingerprint or rec.get("seeds") != list(sp.seeds):
            raise DesignError(f"{f}: a study of another design (protocol, rig, spread or "
                              "software differ): give a new --out, or remove that folder")
        names = [e.name for e in self.plan.effects]
        if sorted(rec["statistics"]) != sorted(names) or rec.get("alpha") != self.plan.alpha:
            rec["statistics"] = study_statistics(trials_table(rec["sessions"]),
                                                 self.plan.effects)
        return rec

    def save(self, rec: dict) -> None:
        rec = rec | {"fingerprint": self.fingerprint, "alpha": self.plan.alpha}
        _write_atomic(self.dir / f"{rec['key']}.json", rec)


def _write_atomic(f: Path, rec: dict) -> None:
    tmp = f.with_suffix(".part")
    tmp.write_text(json.dumps(json_safe(rec)))
    tmp.replace(f)


def _sessions(plan: DesignPlan, sp: StudyPlan, client, store: Store,
              on_session: Callable[[dict], None]) -> list:
    """A study's sessions: each one kept from an earlier run (its record), else a task."""
    out: list = []
    for seed in sp.seeds:
        kept = store.load_session(seed)
        if kept is not None:
            on_session({"resumed": True})
            out.append(kept)
        else:
            out.append(client.submit(simulate_session, plan.protocol_text, plan.rig_text, seed,
                                     plan.spread, plan.effects,
                                     key=f"session-{store.fingerprint}-{seed}", pure=False))
    return out


def run(plan: DesignPlan, out: Path, client, on_session: Callable[[dict], None],
        on_study: Callable[[dict], None] | None = None) -> list[dict]:
    """Every study of the plan: those kept under ``out`` are read, the others simulated on
    ``client``'s cluster. Returns the studies' records in plan order."""
    from distributed import as_completed

    store = Store(out, plan)
    plans = plan.study_plans()
    done = {sp.key: rec for sp in plans if (rec := store.load(sp)) is not None}
    for sp in plans:
        if sp.key in done:
            for _ in sp.seeds:
                on_session({"resumed": True})
    kind: dict = {}
    futures = []
    for sp in (sp for sp in plans if sp.key not in done):
        sessions = _sessions(plan, sp, client, store, on_session)
        study = client.submit(reduce_study, sp.key, sp.seeds, plan.effects, *sessions,
                              key=f"study-{store.fingerprint}-{sp.key}", pure=False)
        fresh = [f for f in sessions if not isinstance(f, dict)]
        kind.update({f.key: "session" for f in fresh})
        kind[study.key] = "study"
        futures += fresh + [study]
    try:
        for fut in as_completed(futures):
            if fut.status == "error":
                raise DesignError(f"{fut.key} failed: {fut.exception()}")
            if kind[fut.key] == "session":
                store.save_session(fut.result())
                on_session({"resumed": False})
                continue
            rec = fut.result()
            store.save(rec)
            store.forget_sessions(tuple(rec["seeds"]))
            done[rec["key"]] = rec
            if on_study:
                on_study(rec)
    finally:
        unfinished = [f for f in futures if not f.done()]
        if unfinished:
            client.cancel(unfinished)
    return [done[sp.key] for sp in plans]

