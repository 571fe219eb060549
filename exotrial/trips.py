"""The safety's trip codes and flags, and their names: one declaration for every process.

A leaf module (it imports nothing of the package) so that the compiled loop
(:mod:`exotrial.kernel`), the plain safety (:mod:`exotrial.device.safety`, which documents
what trips each), the session and the GUI all read the same numbers. Codes are bits, so a
sample's ``safety`` channel can carry the flags (``ANGLE_LIMIT``, ``SATURATED``) beside a trip.
A trial's :class:`Outcome` is decided here too, from how it ended and its trip code.
"""

from __future__ import annotations

from enum import StrEnum

NONFINITE, VELOCITY, ENERGY, OSCILLATION, OPERATOR, WATCHDOG, DEADLINE = (1, 2, 4, 8, 16, 32, 64)
SENSOR, STALE, RIG, ANGLE_HARD, SENSOR_STALE = 1024, 2048, 4096, 8192, 16384
SENSOR_IMPLAUSIBLE = 32768
#: the session side lost the device worker mid-trial (it died, or fell silent for
#: DEAD_AFTER_S): never raised in a loop, the code of the trial's end the session records
WORKER_LOST = 65536
ANGLE_LIMIT, SATURATED = 256, 512
TRIP_NAMES = {NONFINITE: "non-finite value", VELOCITY: "velocity limit", ENERGY: "energy budget "
              "(passivity observer)", OSCILLATION: "oscillation above the voluntary band",
              OPERATOR: "operator stop", WATCHDOG: "watchdog", DEADLINE: "deadline misses",
              SENSOR: "sensor value out of range", STALE: "encoder frozen under torque",
              RIG: "rig fault", ANGLE_HARD: "arm beyond the hard angle limit",
              SENSOR_STALE: "sensor value stale",
              SENSOR_IMPLAUSIBLE: "sensors disagree", WORKER_LOST: "device worker lost"}


class Outcome(StrEnum):
    """How a trial ended, as its file's ``outcome`` attribute and the session's manifest
    record it (a StrEnum: it compares equal to, and is written as, its word)."""

    COMPLETE = "complete"  # ran to its end (or to the subject's difficulty report)
    ABORTED = "aborted"  # stopped early: a safety trip, the operator's stop or abort
    INCOMPLETE = "incomplete"  # the worker was lost: what arrived is kept
    FAILED = "failed"  # ran, but could not be recorded
    REFUSED = "refused"  # never ran (a latched fault, no tare)
    KEPT = "kept"  # ran, not yet written (the disk was full): written at Reset or on resume
    SKIPPED = "skipped"  # the operator skipped it


def outcome(done: bool, difficulty: bool, code: int) -> Outcome:
    """A trial that ran: complete if it reached its end or the difficulty report it waited
    for; otherwise incomplete if the worker was lost, aborted for any other trip or stop."""
    if done or difficulty:
        return Outcome.COMPLETE
    return Outcome.INCOMPLETE if code == WORKER_LOST else Outcome.ABORTED
