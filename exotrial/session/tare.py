"""The sensors' zero at rest, before the first coupled trial: the drive enabled at zero
torque, the subject keeping still; the means of the settled part are subtracted from every
later reading (in the worker)."""

from __future__ import annotations

import datetime as _dt
from dataclasses import dataclass

import numpy as np

from ..device.client import TrialRefused, WorkerDied
from ..device.trial import CH, TrialSpec
from ..protocol import TrialPlan
from ..storage import SessionStore

#: the tare: 0.3 s for the drive's enable transient, then 1.2 s averaged (torque noise
#: 0.03 N·m RMS -> its mean to ~1e-3; ours, not the paper's)
TARE_S, TARE_SETTLE_S = 1.5, 0.3


@dataclass(frozen=True)
class Tare:
    """A tare's outcome: the zero (torque offset N·m, IMU bias rad/s²), or why it failed."""

    zero: tuple[float, float] | None
    why: str = ""


def take_tare(dev, plan: TrialPlan, dt: float, imu_rate_hz: float,
              store: SessionStore) -> Tare:
    """Run the rest trial on ``dev`` before ``plan``; the zero is recorded in the manifest's
    values with how it was taken and its noise."""
    n = round(TARE_S / dt)
    spec = TrialSpec(TARE_S, True, False, ((0.0, 0.0),), 0.0, 1.0, excitation=(0.0,) * n,
                     rest=True)
    try:
        data, ended = dev.run_trial(spec)
    except (TrialRefused, WorkerDied) as e:
        return Tare(None, f"sensor zero before {plan.label} failed: {e}")
    if not ended.done or len(data) < n // 2:
        return Tare(None, f"sensor zero before {plan.label} did not complete: "
                          f"{ended.fault or ended.stop_reason or 'stopped'}")
    rest = data[round(TARE_SETTLE_S / dt):]
    tau, acc = rest[:, CH["tau_s"]], rest[:, CH["acc"]]
    zero = (float(np.mean(tau)), float(np.mean(acc)))
    how = {"before_trial": plan.seq, "at": _dt.datetime.now().astimezone().isoformat(
        timespec="seconds"), "how": f"mean over {TARE_S - TARE_SETTLE_S:.1f} s at rest, "
        "drive enabled at zero torque, before the first coupled trial; subtracted from "
        "every later reading"}
    imu_samples = max(1.0, (TARE_S - TARE_SETTLE_S) * imu_rate_hz)
    store.set_value("tau_offset", zero[0], {
        **how, "noise_rms": float(np.std(tau)), "unit": "N m",
        "standard_error": float(np.std(tau) / np.sqrt(len(tau)))})
    store.set_value("imu_bias", zero[1], {
        **how, "noise_rms": float(np.std(acc)), "unit": "rad/s^2",
        "standard_error": float(np.std(acc) / np.sqrt(imu_samples))})
    return Tare(zero)
