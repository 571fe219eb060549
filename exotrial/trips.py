"""The safety's trip codes and flags, and their names: one declaration for every process.

A leaf module (it imports nothing of the package) so that the compiled loop
(:mod:`exotrial.kernel`), the plain safety (:mod:`exotrial.device.safety`, which documents
what trips each), the session and the GUI all read the same numbers. Codes are bits, so a
sample's ``safety`` channel can carry the flags (``ANGLE_LIMIT``, ``SATURATED``) beside a trip.
"""

NONFINITE, VELOCITY, ENERGY, OSCILLATION, OPERATOR, WATCHDOG, DEADLINE = (1, 2, 4, 8, 16, 32, 64)
SENSOR, STALE, RIG, ANGLE_HARD, SENSOR_STALE = 1024, 2048, 4096, 8192, 16384
SENSOR_IMPLAUSIBLE = 32768
ANGLE_LIMIT, SATURATED = 256, 512
TRIP_NAMES = {NONFINITE: "non-finite value", VELOCITY: "velocity limit", ENERGY: "energy budget "
              "(passivity observer)", OSCILLATION: "oscillation above the voluntary band",
              OPERATOR: "operator stop", WATCHDOG: "watchdog", DEADLINE: "deadline misses",
              SENSOR: "sensor value out of range", STALE: "encoder frozen under torque",
              RIG: "rig fault", ANGLE_HARD: "arm beyond the hard angle limit",
              SENSOR_STALE: "sensor value stale",
              SENSOR_IMPLAUSIBLE: "sensors disagree"}
