"""The control tick every rig runs, compiled: the I_c schedule, the controller, the safety,
the sensors' cross-check and the task, once the sensors are read.

The real rig's :meth:`~exotrial.device.trial.TrialLoop.tick` calls :func:`control_tick` from
Python between its CAN reads and writes; the simulated rig's compiled run of ticks
(:mod:`exotrial.sim.loop`) calls it between the simulated sensors and the simulated world.
This module imports no simulation (an import contract in pyproject.toml keeps it so).
"""

from __future__ import annotations

from ..channels import Ch
from ..control import controller as ctl
from ..control.admittance import Adm
from ..control.controller import Ctl
from ..jit.compiler import njit
from ..taskmath import Task, task_step
from .checks import cross_check, freshness, safety_check, sensor_stale
from .schedule import switch_due
from .state import Age, Saf, Sensed, Switch, Trial

UNCOUPLED_LEAK_S = 20.0  # the gyro-integrated UNCOUPLED angle leaks toward 0 with this, s


@njit(inline=True)
def scheduled_ic(trial, k, t):
    """A scheduled I_c switch due at time ``t`` (tick ``k``) takes effect."""
    L, sw = trial.state, trial.switches
    j = int(L[Trial.switches])
    if j < sw.shape[0] and switch_due(t, sw[j, Switch.t_s]):
        L[Trial.I_c] = sw[j, Switch.I_c]
        trial.switched_at[j] = k
        L[Trial.switches] = j + 1


@njit(inline=True)
def command(trial, control, io, k, dt):
    """The torque the controller asks for, the velocity the safety watches, the compensator's
    torque and the angle: closed loop (coupled), open loop (commissioning) or none
    (UNCOUPLED, where the ankle IMU measures the leg)."""
    L, c, sensed = trial.state, control.ctl, io.sensed
    theta, gyro = sensed[Sensed.theta], sensed[Sensed.gyro]
    tau_s = sensed[Sensed.tau_s] - L[Trial.tau_offset]
    acc = sensed[Sensed.acc] - L[Trial.imu_bias]
    has_theta = io.ages[Age.pos] == 0.0  # none new this tick: the observer predicts only
    if L[Trial.excited] != 0.0:  # commissioning: open loop, the observer told what was sent
        ctl.correct(c, theta, has_theta)
        ex = trial.excitation
        return (ex[k] if k < ex.shape[0] else 0.0), c[Ctl.omega_hat], 0.0, theta
    if L[Trial.coupled] != 0.0:
        c[Ctl.I_c] = L[Trial.I_c]
        tau = ctl.step(control, theta, has_theta, tau_s, acc)
        return tau, c[Ctl.omega_hat], c[Ctl.tau_ic], theta
    # angle by integrating the gyro, leaking toward 0 with a 20 s time constant so that bias
    # cannot drift it away (the leg hangs at 0 on average)
    L[Trial.theta_imu] += dt * (gyro - L[Trial.theta_imu] / UNCOUPLED_LEAK_S)
    return 0.0, gyro, 0.0, L[Trial.theta_imu]


@njit(inline=True)
def control_tick(trial, control, guard, check, task, io, dt, row):
    """One control period once the sensors are read (``io``): I_c schedule, controller,
    safety, cross-check, task; writes the sample's channels but ``tau_drive`` to ``row`` and
    returns the torque to send. ``dt``: the period that really passed (real time) or the
    trial's (simulated time)."""
    L, f, c, sensed = trial.state, guard.safety, control.ctl, io.sensed
    k = int(L[Trial.k])
    t = k * L[Trial.dt]
    scheduled_ic(trial, k, t)
    freshness(L, io.ages)
    coupled, excited = L[Trial.coupled] != 0.0, L[Trial.excited] != 0.0
    sensor_stale(f, t, coupled, io.ages[Age.tau], io.ages[Age.imu])
    tau, omega, tau_ic, theta = command(trial, control, io, k, dt)
    tau_s = sensed[Sensed.tau_s] - L[Trial.tau_offset]
    acc = sensed[Sensed.acc] - L[Trial.imu_bias]
    sent = safety_check(guard, t, tau, theta, omega, tau_s, tau_ic, dt)
    if excited:
        ctl.predict(c, sent, tau_s)
    elif coupled:  # anti-windup if the safety changed it; the observer's prediction
        ctl.sent(control, sent, tau, tau_s)
    if coupled and not excited:  # no new angle this tick: the observer's prediction
        seen = theta if io.ages[Age.pos] == 0.0 else c[Ctl.theta_hat]
        cross_check(f, check, t, seen, acc, tau_s, sent)
    Om = task_step(task, omega)
    L[Trial.k] = k + 1
    L[Trial.t] = t
    ts = task.state
    row[Ch.t], row[Ch.theta], row[Ch.omega], row[Ch.acc] = t, theta, omega, acc
    row[Ch.tau_s], row[Ch.tau_cmd], row[Ch.tau_ic] = tau_s, sent, tau_ic
    row[Ch.I_c], row[Ch.Omega_h], row[Ch.x_ref] = L[Trial.I_c], Om, ts[Task.x_ref]
    row[Ch.x_h], row[Ch.e_x], row[Ch.theta_ref] = ts[Task.x_h], ts[Task.e_x], control.adm[
        Adm.theta]
    row[Ch.safety], row[Ch.period] = f[Saf.FLAGS], dt
    return sent

