"""What crosses the pipe between the session side and the device worker, declared once.

A message is ``(name, payload)``: a :class:`Command` and one argument from the session side
(:class:`~.client.DeviceClient`), an :class:`Event` and a dict from the worker
(:mod:`.worker`). The names are ``StrEnum`` members, so they compare equal to their strings and
the session log keeps its words; the payload of each is written beside it. A type checker
holds every ``send`` to a member (``mypy`` in CI): a new message is added here or nowhere.
"""

from __future__ import annotations

from enum import StrEnum


class Command(StrEnum):
    """Session side → worker: ``(Command, argument)``."""

    HEARTBEAT = "heartbeat"  # None: the session is alive (every 0.1 s; silence trips WATCHDOG)
    START_TRIAL = "start_trial"  # the TrialSpec as a dict
    CALIBRATING = "calibrating"  # bool: the next trial ends at the subject's difficulty report
    RESET = "reset"  # None: clear a latched fault (the backend's too, if its cause is gone)
    OPERATOR_STOP = "operator_stop"  # None: torque off now, latched
    SET_IC = "set_ic"  # float, kg·m²: I_c from now on (mid-trial)
    ABORT = "abort"  # None: end the trial without a fault
    DIFFICULTY = "difficulty"  # None: the subject reported difficulty (the operator's button)
    HOST_LOSS = "host_loss"  # None: commissioning, the drive's reaction to a lost host
    HOST_PROBE = "host_probe"  # float, s: commissioning, the platform's 1 kHz timing
    SHUTDOWN = "shutdown"  # None: the drive disabled, the bus closed, the process ends


class Event(StrEnum):
    """Worker → session side: ``(Event, dict)``; the dict's keys are written beside each."""

    READY = "ready"  # policy, pid, spin_us, kernel_warm_s, the rig's came_up record, host, ...
    FAILED = "failed"  # reason: the rig did not come up (one line)
    HEARTBEAT = "heartbeat"  # t: the worker's answer to the session's heartbeat
    IDLE = "idle"  # the rig between trials (RigBackend.idle), ~20 Hz
    FAULT = "fault"  # reason, code (trips.py), idle (True: found between trials)
    REFUSED = "refused"  # reason: a trial not started (a latched fault, no commissioning)
    RESET_DONE = "reset_done"  # fault: what is left of the backend's own fault ("" none)
    STATUS = "status"  # t, I_c, flags: the running trial, ~50 Hz
    TRIAL_STARTED = "trial_started"  # n: the trial's ticks
    TRIAL_ENDED = "trial_ended"  # n, done, stop_reason, difficulty, fault, timing, sensors ...
    HOST_LOSS = "host_loss"  # the measured reaction (RigBackend.host_loss)
    HOST_PROBE = "host_probe"  # the platform's timing (host_timing.probe)
    # made by the session side's client itself, never sent by the worker
    WORKER_SILENT = "worker_silent"  # silent_s: nothing heard mid-trial for that long
    CLOSED = "_closed"  # the pipe closed (the worker is gone)
