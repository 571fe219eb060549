"""The tick's state: each array's layout, and the named bundles the compiled functions take.

A bundle is a :class:`typing.NamedTuple` of arrays; numba passes it as one argument and reads
its fields by name (``guard.safety[Saf.FLAGS]``), so a compiled signature names what it takes
instead of listing 17-26 arrays by position. A new state variable is one new member of its
layout; a new array is one new field of its bundle, filled where the bundle is made (the
views' ``arrays`` properties). No member's or field's position carries meaning: code reads
them by name, and where a layout is copied whole (a reset) it lists the members it keeps.
"""

from __future__ import annotations

from enum import auto
from typing import NamedTuple

import numpy as np

from ..jit.layout import Layout


class Saf(Layout):
    """The safety's state: its limits (set from SafetyLimits, :data:`SAF_LIMITS`), the trip
    kept with its values, and what the checks carry from tick to tick."""

    TORQUE_LIMIT = auto()
    ANGLE_MIN = auto()
    ANGLE_MAX = auto()
    VEL_LIMIT = auto()
    E_BUDGET = auto()
    OSC_RMS = auto()
    STALE_S = auto()
    STALE_TORQUE = auto()
    HARD_MARGIN = auto()
    A_OSC = auto()
    K_OSC = auto()
    TORQUE_MAX_AGE = auto()
    IMU_MAX_AGE = auto()
    IMU_DISAGREE = auto()
    TORQUE_DISAGREE = auto()
    PLAUS_FOR = auto()
    TRIP_CODE = auto()  # the first trip: its code (0: none), its time and its values (v_*)
    TRIP_T = auto()
    v_tau = auto()  # a first trip's values, by what they are (safety.TRIP_VALUES)
    v_theta = auto()
    v_omega = auto()
    v_tau_s = auto()
    v_unchanged_s = auto()
    v_energy_J = auto()
    v_rms_Nm = auto()
    v_imu_err = auto()
    v_torque_err = auto()
    v_which = auto()  # the sensor a SENSOR_IMPLAUSIBLE or SENSOR_STALE names: 1 torque/IMU
    v_a_enc = auto()
    v_ticks = auto()
    v_torque_age_ms = auto()
    v_imu_age_ms = auto()
    v_age_s = auto()
    FLAGS = auto()  # every trip's and limit's bit (trips.py)
    HOLD_ZERO = auto()  # the worker's controlled end: send zero
    E_I = auto()
    E_SUM = auto()
    LP_S = auto()
    OSC_MS = auto()
    PEAK_E = auto()
    PEAK_OSC = auto()
    LAST_THETA = auto()
    SAME_S = auto()


#: the members set from the limits, kept by a reset; every other member is cleared
SAF_LIMITS = (Saf.TORQUE_LIMIT, Saf.ANGLE_MIN, Saf.ANGLE_MAX, Saf.VEL_LIMIT, Saf.E_BUDGET,
              Saf.OSC_RMS, Saf.STALE_S, Saf.STALE_TORQUE, Saf.HARD_MARGIN, Saf.A_OSC,
              Saf.K_OSC, Saf.TORQUE_MAX_AGE, Saf.IMU_MAX_AGE, Saf.IMU_DISAGREE,
              Saf.TORQUE_DISAGREE, Saf.PLAUS_FOR)


class Plaus(Layout):
    """The sensors' cross-check: its constants, then the angle history, the last torques, the
    ticks over each limit, the peaks and the errors now."""

    P_DT = auto()
    P_JD = auto()
    P_BM = auto()
    P_TH2 = auto()
    P_TH1 = auto()
    P_PREV_S = auto()
    P_PREV_C = auto()
    P_OVER_IMU = auto()
    P_OVER_TQ = auto()
    P_PEAK_IMU = auto()
    P_PEAK_TQ = auto()
    P_IMU_ERR = auto()
    P_TQ_ERR = auto()


class PlausLP(Layout):
    """The cross-check's four low-passes (rows of ``Check.lowpasses``), the same filter on
    both sides of each comparison."""

    imu = auto()  # the IMU's angular acceleration
    encoder = auto()  # the encoder angle's second difference
    sensor = auto()  # the torque sensor
    model = auto()  # the drive model's prediction of it


class Sensed(Layout):
    """The sensors' reading of one tick, as the rig reports it."""

    theta = auto()  # encoder angle, rad
    tau_s = auto()  # sensor torque, N·m
    acc = auto()  # IMU angular acceleration, rad/s²
    gyro = auto()  # IMU angular velocity, rad/s


class Age(Layout):
    """How old each sensor's newest value is, s (0: new this tick)."""

    tau = auto()
    imu = auto()
    pos = auto()


class Trial(Layout):
    """One trial's state: its constants, then the tick count, the I_c in force, the
    UNCOUPLED angle, the sensors' freshness and how many I_c switches are done."""

    dt = auto()
    coupled = auto()
    excited = auto()  # commissioning: the torque is the excitation's, open loop
    tau_offset = auto()
    imu_bias = auto()
    k = auto()
    t = auto()
    I_c = auto()
    theta_imu = auto()  # UNCOUPLED: leg angle from the ankle gyroscope
    torque_new = auto()  # ticks with a new torque value
    imu_new = auto()
    torque_age_max = auto()  # the oldest value each had to use, s
    imu_age_max = auto()
    switches = auto()  # I_c switches done


class Switch(Layout):
    """A row of the trial's pending I_c switches."""

    t_s = auto()  # when, s into the trial
    I_c = auto()  # to what, kg·m²


class TrialArrays(NamedTuple):
    """The trial's own arrays (:class:`~exotrial.device.trial.TrialLoop`)."""

    state: np.ndarray  #: :class:`Trial`
    switches: np.ndarray  #: the pending I_c switches, rows of :class:`Switch`
    switched_at: np.ndarray  #: the tick each switch was done at (-1: not yet)
    excitation: np.ndarray  #: commissioning: the torque per tick, N·m (empty otherwise)


class Guard(NamedTuple):
    """The safety's arrays (:class:`~exotrial.device.safety.Safety`)."""

    safety: np.ndarray  #: :class:`Saf`
    energy: np.ndarray  #: the passivity observer's window of per-tick energies, J


class Check(NamedTuple):
    """The sensors' cross-check's arrays (:class:`~exotrial.device.plausibility.Plausibility`)."""

    state: np.ndarray  #: :class:`Plaus`
    lowpasses: np.ndarray  #: a low-pass's sections per :class:`PlausLP` member


class Io(NamedTuple):
    """What the rig gave this tick: the reading and its ages."""

    sensed: np.ndarray  #: :class:`Sensed`
    ages: np.ndarray  #: :class:`Age`


def new_io() -> Io:
    """A zeroed reading and ages."""
    return Io(np.zeros(len(Sensed)), np.zeros(len(Age)))
