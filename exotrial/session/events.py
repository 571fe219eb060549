"""What the session runner tells its views (the GUI, the command line) and its log, declared once.

``runner.emit(RunnerEvent.X, **info)`` reaches every listener and (but for :data:`.log.QUIET`)
the session log, which keeps the event's string. Three of them pass the device worker's own
events on (:class:`~exotrial.device.messages.Event`: ``fault``, ``status``,
``worker_silent``); the GUI adds two of its own (``error``, ``log``), made in
:mod:`exotrial.gui.bridge`. The keys of each are written beside it.
"""

from __future__ import annotations

from enum import StrEnum


class RunnerEvent(StrEnum):
    NOTICE = "notice"  # message: said once (the first run on a machine compiles)
    DEVICE = "device"  # backend, clock, policy, ...: the worker is up
    WORKER_CLOSED = "worker_closed"  # the worker was shut down
    STATE = "state"  # old, new: the session's state machine moved
    COMMAND = "command"  # action: an operator's command taken
    REFUSED = "refused"  # action, reason: a command or a trial refused
    SKIPPED = "skipped"  # plan, seq
    NOTE = "note"  # text: the operator's note
    FAULT = "fault"  # reason (and the worker's code): the session stops
    WARNING = "warning"  # message: e.g. Omega_ref may be too high for this subject
    RIG = "rig"  # at, and the rig's status: at a trial's start and end
    TRIAL_STARTED = "trial_started"  # plan, seq
    TRIAL_ENDED = "trial_ended"  # plan, outcome, t_c, ...
    COUNTDOWN = "countdown"  # left_s, plan: before a trial (real time)
    REST = "rest"  # left_s, plan: after a trial (real time)
    TARE = "tare"  # plan, duration_s: the subject keeps still for the sensor zero
    TARED = "tared"  # tau_offset, imu_bias
    CALIBRATED = "calibrated"  # I_c, why
    STATUS = "status"  # t, I_c, flags: the worker's, ~50 Hz
    WORKER_SILENT = "worker_silent"  # silent_s
    # the GUI's own (gui/bridge.py)
    ERROR = "error"  # reason: a runner call raised in the GUI's trial thread
    LOG = "log"  # event, message: a session log record the operator window shows
