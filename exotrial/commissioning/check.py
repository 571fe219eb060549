"""`exotrial-rig check`: is every sensor there, fresh, at rest where it should be, and wired
with the right sign and scale? One row a check, each with its measured value, the expected
range and pass or fail, from one run: 2 s of zero torque, then four bounded torque pulses.

Expected ranges (ours; the paper gives none):

* torque-sensor frames: a new value in at least 95 % of the control periods (the loop trips
  SENSOR_STALE after 3 without one); IMU: within ±10 % of the rig file's ``imu_rate_hz``;
* at rest: torque offset within ±0.5 N·m (a tenth of the subject's typical swing torque, and
  well under the 1.5 N·m the cross-check tolerates) with noise under 0.1 N·m RMS; IMU bias
  within ±0.5 rad/s² (at I_c = -0.15 a 0.075 N·m push) with noise under 3 rad/s² RMS (the
  5 Hz cross-check filter brings 3 down to ~0.5); the arm still (encoder range under 0.01 rad);
* pulses of ±``amplitude`` N·m (default 1.5, at most 2): the encoder accelerates with the
  torque: θ̈ per N·m of command (gravity and damping regressed out) between half and twice
  the model's 1/(I_arm + J_d), positive; the IMU's angular acceleration against the encoder's second
  derivative (both through the same zero-phase 10 Hz low-pass): slope 0.9-1.1 (the issue's
  10 %); the torque sensor against the drive side's ``J_d θ̈ + b_m θ̇ - τ_m`` (device/
  plausibility.py's model): slope 0.8-1.25, positive (sign), the rest the drive model's error.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from scipy import signal

from ..device import drive_watchdog
from ..device.can_rig import START_MEAN_S
from ..device.messages import TrialEnded
from ..device.trial import CH
from .excitation import pulses
from .fit import derivatives

MAX_PULSE_NM = 2.0
REST_S = START_MEAN_S[1]  # the arm hanging before the first pulse; the CAN rig's sensor
# summary gives each quantity's mean over the same part (START_MEAN_S)
TORQUE_FRESH_SHARE = 0.95
CHECK_CUTOFF_HZ = 10.0


@dataclass
class Row:
    """One line of the check's table."""

    group: str
    name: str
    value: str
    expected: str
    ok: bool
    message: str = ""

    def as_dict(self) -> dict:
        return asdict(self)


def signal_for_check(dt: float, amplitude: float) -> tuple[np.ndarray, float]:
    if not 0 < amplitude <= MAX_PULSE_NM:
        raise ValueError(f"pulse amplitude {amplitude} N m: it must be in (0, {MAX_PULSE_NM}]")
    return pulses(dt, amplitude, rest_s=REST_S)


def bus_rows(backend: str, ready: dict, idle: dict) -> list[Row]:
    """The drive and its bus (CAN backends): identity, heartbeats, error history."""
    if backend == "sim":
        return [Row("bus", "drive and bus", "simulated rig", "(CAN rigs only)", True,
                    "the simulated rig has no bus; check can_sim for the CAN path")]
    rows = []
    ident = ready.get("drive_identity") or {}
    rows.append(Row("bus", "drive identity (0x1018)",
                    ", ".join(f"{k} 0x{v:08X}" for k, v in ident.items()) or "none",
                    "read, and matching the EDS", bool(ident),
                    "" if ident else "the drive's identity could not be read"))
    rows += _liveness_rows(ready, idle.get("heartbeat_age_ms", math.inf))
    hist = ready.get("error_history")
    if hist is None:
        rows.append(Row("bus", "error history (0x1003)", "not provided by this drive",
                        "(optional in CiA 301)", True))
    else:
        ok = not hist
        rows.append(Row("bus", "error history (0x1003)", f"{len(hist)} logged" + (
            ": " + ", ".join(f"0x{c & 0xFFFF:04X}" for c in hist) if hist else ""), "empty", ok,
            "" if ok else "the drive logged faults before: review them (codes per CiA 402), "
            "then clear the history (write 0 to 0x1003:00)"))
    return rows


def _liveness_rows(ready: dict, age: float) -> list[Row]:
    """Each side sees the other alive: heartbeats both ways, or on a drive without a
    heartbeat consumer node guarding (the loop's guard requests, the drive's answers)."""
    wd = ready.get("watchdog") or {}
    if wd.get("detection") == drive_watchdog.LIFE_GUARDING:
        cfg = wd.get("configured", {})
        guard, factor = cfg.get("0x100C:00", 0), cfg.get("0x100D:00", 0)
        limit = drive_watchdog.answers_lost_after_ms(wd)
        ok = age < limit
        return [Row("bus", "node guarding, drive -> host", f"last answer {age:.0f} ms ago",
                    f"< {limit} ms (its answers to the guard requests)", ok,
                    "" if ok else "the drive does not answer the guard requests"),
                Row("bus", "node guarding, host -> drive", f"a guard request every {guard} ms, "
                    f"life time {guard * factor} ms (no heartbeat consumer)",
                    "configured and read back at start-up", bool(guard and factor),
                    "" if guard and factor else "node guarding not configured")]
    hb = ready.get("heartbeat") or {}
    period = hb.get("drive_producer_ms") or 100
    ok = age < 3 * period
    return [Row("bus", "heartbeat, drive -> host", f"last {age:.0f} ms ago",
                f"< {3 * period} ms (3 of its {period} ms periods)", ok,
                "" if ok else "the drive's heartbeat is not arriving"),
            Row("bus", "heartbeat, host -> drive",
                f"drive consumes it, timeout {hb.get('drive_consumer_of_host_ms')} ms",
                "configured and read back at start-up", bool(hb),
                "" if hb else "no heartbeat consumer configured")]


def state_row(info: TrialEnded, idle_after: dict) -> Row:
    """The run enabled the drive (operation enabled) and disabled it again after."""
    ran = info.done or info.n > 0
    after = str(idle_after.get("drive", "?"))
    ok = ran and after != "operation enabled"
    return Row("drive", "state machine", f"enabled for the run, then '{after}'",
               "operation enabled -> disabled", ok,
               "" if ok else (info.fault or f"the drive stayed '{after}'"))


def sensor_rows(fresh: dict, ticks: int, dt: float, imu_rate_hz: float) -> list[Row]:
    """Frames at their rates, as the loop counted them (device/trial.py: a tick whose sensor
    age is 0 got a new value), and the oldest value the loop had to use."""
    dur = ticks * dt
    share = fresh.get("torque_new", 0) / ticks if ticks else 0.0
    rate = fresh.get("imu_new", 0) / dur if dur else 0.0
    ok_t, ok_i = share >= TORQUE_FRESH_SHARE, abs(rate / imu_rate_hz - 1) <= 0.1
    age_t, age_i = fresh.get("torque_age_max_s", 0) * 1e3, fresh.get("imu_age_max_s", 0) * 1e3
    return [Row("sensors", "torque sensor frames", f"new in {share:.1%} of periods, oldest "
                f"{age_t:.0f} ms", f">= {TORQUE_FRESH_SHARE:.0%} (one per period)", ok_t,
                "" if ok_t else "the torque sensor's frames are missing or late"),
            Row("sensors", "IMU frames", f"{rate:.0f} Hz, oldest {age_i:.0f} ms",
                f"{imu_rate_hz:.0f} Hz ± 10 %", ok_i,
                "" if ok_i else "the IMU's frames are missing or at the wrong rate")]


def source_rows(sensors: dict, data: np.ndarray, dt: float, imu_rate_hz: float,
                 saturating: list[str]) -> list[Row]:
    """One row per sensor quantity (CAN rigs): its source and frame or object, the rate its
    feed delivered at, the latency to the SYNC (mean, max), its value at rest (the first 2 s,
    the arm hanging), and whether its range would saturate in normal use."""
    rest = data[round(START_MEAN_S[0] / dt):round(REST_S / dt)]
    channel = {"torque": "tau_s", "gyro": "omega", "acc": "acc"}
    rows = []
    feeds = sensors.get("feeds", {})
    for q, src in sensors.get("sources", {}).items():
        feed = feeds.get(src["feed"], {})
        rate = feed.get("rate_hz", 0.0)
        want = 1.0 / dt if q == "torque" else imu_rate_hz
        start = sensors.get("start_means", {})
        at_rest = (f", at rest {float(np.mean(rest[:, CH[channel[q]]])):+.3f}"
                   if q in ("torque", "acc") and len(rest) else
                   f", at rest {start[q]:+.3f}" if q in start else
                   f", newest {sensors.get('values', {}).get(q, 0.0):+.3f}")
        sat = [w for w in saturating if w.startswith(q + " ")]
        ok = abs(rate / want - 1) <= 0.1 and not sat
        lat = feed.get("latency_ms_mean")
        value = (f"{rate:.0f} Hz, latency {lat:.2f} ms (max {feed.get('latency_ms_max', 0):.2f})"
                 if lat is not None else "no frames") + at_rest
        rows.append(Row("sensors", f"{q}: {src['source']}, {src['where']}", value,
                        f"{want:.0f} Hz ± 10 %, range not saturating", ok,
                        "" if ok else (sat[0] if sat else f"its feed ({src['feed']}) is missing "
                                       "or at the wrong rate")))
    rejected = sensors.get("rejected", {})
    if rejected:
        rows.append(Row("sensors", "values rejected", "; ".join(f"{k}: {v}" for k, v in
                                                             list(rejected.items())[:4]),
                        "none", False, "frames the loop could not use (see each reason)"))
    return rows


def rest_rows(data: np.ndarray, dt: float) -> tuple[list[Row], dict]:
    """Offsets and noise over the first 2 s (zero torque, the arm hanging)."""
    n = round(REST_S / dt)
    seg = data[round(0.2 / dt):n]  # after the drive's enable transient
    tau, acc, th = seg[:, CH["tau_s"]], seg[:, CH["acc"]], seg[:, CH["theta"]]
    vals = {"tau_offset": float(np.mean(tau)), "tau_noise": float(np.std(tau)),
            "imu_bias": float(np.mean(acc)), "imu_noise": float(np.std(acc)),
            "theta_rest": float(np.mean(th)), "theta_range": float(np.ptp(th))}
    rows = [
        Row("rest", "torque-sensor offset", f"{vals['tau_offset']:+.3f} N m", "within ± 0.5",
            abs(vals["tau_offset"]) <= 0.5),
        Row("rest", "torque-sensor noise", f"{vals['tau_noise']:.3f} N m RMS", "< 0.1",
            vals["tau_noise"] < 0.1),
        Row("rest", "IMU bias", f"{vals['imu_bias']:+.3f} rad/s^2", "within ± 0.5",
            abs(vals["imu_bias"]) <= 0.5),
        Row("rest", "IMU noise", f"{vals['imu_noise']:.2f} rad/s^2 RMS", "< 3",
            vals["imu_noise"] < 3.0),
        Row("rest", "arm at rest", f"encoder range {vals['theta_range']:.4f} rad", "< 0.01",
            vals["theta_range"] < 0.01)]
    for r in rows:
        if not r.ok:
            r.message = f"{r.name} out of range: check the sensor (and that nobody touches the arm)"
    return rows, vals


def _lowpass(x: np.ndarray, dt: float) -> np.ndarray:
    sos = signal.butter(4, CHECK_CUTOFF_HZ, fs=1.0 / dt, output="sos")
    return signal.sosfiltfilt(sos, x)


def _slope(x: np.ndarray, y: np.ndarray) -> float:
    """Least-squares slope of y on x (both mean-removed)."""
    x, y = x - x.mean(), y - y.mean()
    return float(x @ y / (x @ x)) if x @ x > 0 else math.nan


def sign_rows(data: np.ndarray, dt: float, J_d: float, b_m: float, I_arm: float,
              t_pulses: float) -> list[Row]:
    """Encoder, IMU and torque sensor against the commanded pulses and each other."""
    seg = data[round(t_pulses / dt):]
    cmd, theta = seg[:, CH["tau_cmd"]], seg[:, CH["theta"]]
    th, om, acc_enc = derivatives(theta, dt)
    acc_enc = _lowpass(acc_enc, dt)
    acc_imu = _lowpass(seg[:, CH["acc"]], dt)
    tau_s = _lowpass(seg[:, CH["tau_s"]], dt)
    pred = J_d * acc_enc + b_m * om - _lowpass(cmd, dt)  # drive side: τ_s = J_d θ̈ + b_m θ̇ - τ_m
    edge = round(0.3 / dt)
    s = slice(edge, len(th) - edge)
    k_imu, k_tau = _slope(acc_enc[s], acc_imu[s]), _slope(pred[s], tau_s[s])
    # the encoder's θ̈ per N·m of command, the arm's gravity and damping regressed out: the
    # inverse of the inertia the drive moves, positive when the encoder and torque agree
    X = np.column_stack([_lowpass(cmd, dt), np.sin(th), om, np.ones_like(th)])[s]
    gain = float(np.linalg.lstsq(X, acc_enc[s], rcond=None)[0][0])
    want = 1.0 / (I_arm + J_d)
    ok = 0.5 * want <= gain <= 2.0 * want
    why = ("the encoder angle accelerates against the commanded torque: encoder reversed (or "
           "the drive's torque polarity); fix the wiring or the drive's polarity" if gain < 0
           else f"the encoder's acceleration per N m is {gain / want:.2f} of the model's: check "
           "counts_per_rev and the drive's rated torque")
    rows = [Row("wiring", "encoder sign", f"θ̈ per N m {gain:+.2f}",
                f"{0.5 * want:.1f} to {2 * want:.1f} (1/(I_arm+J_d))", ok, "" if ok else why)]
    ok = 0.9 <= k_imu <= 1.1
    why = ("the IMU's angular acceleration has the wrong sign against the encoder: IMU "
           "reversed (or, if the encoder row fails too, the encoder)" if k_imu < 0 else
           f"the IMU's scale is {k_imu:.2f} of the encoder's: check its axes, radius and units")
    rows.append(Row("wiring", "IMU vs encoder (scale)", f"slope {k_imu:+.3f}", "0.90 to 1.10",
                    ok, "" if ok else why))
    ok = 0.8 <= k_tau <= 1.25
    why = ("the torque sensor's sign is reversed against the commanded torque" if k_tau < 0
           else f"the torque sensor reads {k_tau:.2f} of the drive model's torque: check its "
           "scale (N m per count) and the drive's rated torque in the rig file")
    rows.append(Row("wiring", "torque sensor vs drive (sign, scale)", f"slope {k_tau:+.3f}",
                    "0.80 to 1.25", ok, "" if ok else why))
    return rows


def format_table(rows: list[Row]) -> str:
    """The printed table: check, value, expected, PASS/FAIL, and why under a failing row."""
    w1 = max(len(r.name) for r in rows)
    w2 = max(len(r.value) for r in rows)
    w3 = max(len(r.expected) for r in rows)
    out = [f"{'check':<{w1}}  {'measured':<{w2}}  {'expected':<{w3}}  result"]
    for r in rows:
        out.append(f"{r.name:<{w1}}  {r.value:<{w2}}  {r.expected:<{w3}}  "
                   f"{'PASS' if r.ok else 'FAIL'}")
        if not r.ok and r.message:
            out.append(f"  -> {r.message}")
    return "\n".join(out)


def host_loss_row(result: dict, watchdog: dict) -> Row:
    """The drive withheld from its host (drive_watchdog.host_loss): it must leave operation
    enabled and send its EMCY within the consumer time + the margin."""
    if "not_applicable" in result:
        return Row("bus", "host loss", "simulated rig", "(CAN rigs only)", True,
                   result["not_applicable"])
    if "not_run" in result:  # e.g. the pulse run before it tripped: the row says so, and why
        return Row("bus", "host loss", "not run", "measured", False,
                   f"not measured: {result['not_run']}; mend that and run "
                   "the check again")
    how = watchdog.get("path", "?")
    ms = result.get("reaction_ms")
    emcy = result.get("emcy")
    value = (f"{ms:.0f} ms, EMCY 0x{emcy:04X}" if ms is not None else "no EMCY") + \
        f", then '{result.get('state') or '?'}' (NMT {result.get('nmt') or '?'}; by {how}" + (
        f" on {watchdog['detection']})" if watchdog.get('detection') else ")")
    return Row("bus", "host loss", value,
               f"leaves operation enabled, EMCY within {result.get('limit_ms', 0):.0f} ms",
               bool(result.get("ok")), "" if result.get("ok") else
               f"{result.get('why')}: the drive does not stop by itself when the host dies; "
               "check its heartbeat consumer or node guarding and its fault reaction (0x1016 "
               "or 0x100C/0x100D, 0x605E, 0x6007)")


def host_rows(probe: dict) -> list[Row]:
    """The loop's computer: the scheduling it got (and how to grant SCHED_FIFO where it was
    refused), its CPU and memory, and the probe of its 1 kHz timing."""
    policy = str(probe.get("policy", "?"))
    fifo = "SCHED_FIFO" in policy or "throttled" in policy
    pinned = probe.get("cpu")
    rows = [Row("host", "scheduling", policy + (f", CPU {pinned}, memory "
                                                f"{probe.get('mlockall', '?')}" if pinned
                                                is not None else ""),
                "SCHED_FIFO (or spinning where RT tasks are throttled)", fifo,
                "" if fifo else probe.get("grant", ""))]
    if "periods" not in probe:
        rows.append(Row("host", "1 kHz timing", "not measured", "measured", False,
                        probe.get("why", "")))
        return rows
    ok = bool(probe.get("ok"))
    rows.append(Row(
        "host", "1 kHz timing",
        f"{probe['periods']} periods: error p99 {probe['error_p99_us']:.0f} µs, p99.9 "
        f"{probe['error_p999_us']:.0f} µs, max {probe['error_max_us']:.0f} µs; late "
        f"{probe['late_worst_1000']} in the worst 1000, {probe['over_deadline']} over "
        f"{probe['deadline_ms']:.0f} ms",
        f"<= {probe['late_limit_per_1000']} late in 1000, none over the deadline", ok,
        "" if ok else (f"the rig faulted during the probe ({probe['rig_fault']})"
                       if probe.get("rig_fault") else "this computer would trip DEADLINE in "
                       "trials: close other programs, grant SCHED_FIFO, pin the loop (rig "
                       "file realtime.cpu) on an isolated CPU")))
    return rows
