"""How worker processes start (light: the command-line tools call it before their imports)."""

from __future__ import annotations

import multiprocessing as mp
from multiprocessing import context


def worker_context() -> context.BaseContext:
    """Workers fork from a forkserver that has loaded the worker and its compiled loop once
    (:mod:`exotrial.cli.preload`; the first worker waits for it, every later one starts in
    ~0.02 s); where there is no forkserver (Windows), they are spawned. Never forked from the
    session process itself: its threads (the GUI's, the event reader's) must not be copied into
    the loop."""
    if "forkserver" in mp.get_all_start_methods():
        ctx = mp.get_context("forkserver")
        ctx.set_forkserver_preload(["exotrial.cli.preload"])
        return ctx
    return mp.get_context("spawn")


def start_early() -> None:
    """Start the forkserver now, so that its loading (~1.5 s) overlaps the caller's own start-up
    instead of delaying the first worker. Harmless where there is none."""
    if worker_context().get_start_method() == "forkserver":
        from multiprocessing import forkserver

        forkserver.ensure_running()
