"""Protocol models: what a researcher writes in a protocol YAML (paper §2.3.1, §2.3.5).

Every model is frozen and forbids unknown keys. Units are in the field names (``_s`` seconds,
``_hz`` hertz, ``_kgm2`` kg·m², ``_Nm`` N·m, ``_rad``, ``_rad_s``) and in the descriptions, which
also feed the JSON Schema that editors use for completion.

Checks that need more than one field (a catch trial inside its block, I_c inside the rig's
safety limit, calibration before a calibrated ASSIST block) live in :func:`semantic_problems`,
so the loader can point at the exact line of the offending field.
"""

from __future__ import annotations

from enum import StrEnum
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationInfo, model_validator

#: The most negative I_c any rig may be driven with: the exoskeleton's own net inertia
#: I_arm + I_e^d = 0.22 kg·m² (paper §2.2.2). Beyond it the exoskeleton would feel like a
#: negative inertia at low frequency. A protocol's ``controller.I_c_limit_kgm2`` and a rig file
#: may only be *less* negative than this.
IC_HARD_LIMIT_KGM2 = -0.22


class Condition(StrEnum):
    """Experimental condition of a trial (paper §2.3.1) plus the two non-condition steps."""

    PREFERRED = "PREFERRED"
    UNCOUPLED = "UNCOUPLED"
    BASELINE = "BASELINE"
    CALIBRATION = "CALIBRATION"
    ASSIST = "ASSIST"


class CatchType(StrEnum):
    """Catch-trial kinds of §2.3.5: I_c off for a window (#4, #8) or for the whole trial (#11)."""

    IC_OFF_WINDOW = "ic_off_window"
    IC_OFF = "ic_off"


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


Seconds = Annotated[float, Field(gt=0)]


class TaskSettings(_Model):
    """The two-cursor sprint task (paper §2.3.1, Figure 5)."""

    trial_duration_s: Seconds = Field(15.0, description="Standard trial duration, s (paper: 15).")
    target_speed_factor: float = Field(
        1.2, gt=0, le=3, description="Omega_ref = factor × preferred RMS velocity (paper: 1.2)."
    )
    rms_window_s: Seconds = Field(
        1.0,
        le=5,
        description="Window of the moving RMS of leg angular velocity that gives Omega_h, s. "
        "Not given by the paper; 1 s spans about one swing cycle at the 0.8-1.2 Hz swing "
        "frequencies of the task.",
    )
    countdown_s: float = Field(3.0, ge=0, description="Countdown shown before each trial, s.")
    rest_s: float = Field(10.0, ge=0, description="Rest between trials, s.")


class PreferredVelocity(_Model):
    """Measurement of the preferred (comfortable) RMS swing velocity, uncoupled (§2.3.1)."""

    duration_s: Seconds = Field(20.0, description="Duration of the free-swing measurement, s.")
    discard_initial_s: float = Field(
        5.0, ge=0, description="Initial part ignored while the subject settles into a rhythm, s."
    )
    statistic: Literal["mean", "median"] = Field(
        "mean", description="How Omega_pref is taken from Omega_h(t) after the discarded part."
    )

    @model_validator(mode="after")
    def _discard_inside(self) -> PreferredVelocity:
        if self.discard_initial_s >= self.duration_s:
            raise ValueError(
                f"discard_initial_s ({self.discard_initial_s}) must be shorter than "
                f"duration_s ({self.duration_s})"
            )
        return self


class IcOffWindowCatch(_Model):
    """Catch trial #4/#8 type: I_c = 0 on [t_on_s, t_off_s], then restored (§2.3.5)."""

    type: Literal["ic_off_window"] = "ic_off_window"
    trial: int = Field(ge=1, description="1-based trial number within the block.")
    t_on_s: float = Field(15.0, ge=0, description="Time I_c is switched to 0, s (paper: 15).")
    t_off_s: float = Field(22.5, gt=0, description="Time I_c is restored, s (paper: 22.5).")
    duration_s: Seconds = Field(
        30.0,
        description="Extended trial duration, s. The paper gives only the 7.5 s off window; "
        "30 s leaves 7.5 s after restoring I_c to see the partial recovery of Figure 7.",
    )


class IcOffCatch(_Model):
    """Catch trial #11 type: I_c = 0 for the whole trial (§2.3.5)."""

    type: Literal["ic_off"] = "ic_off"
    trial: int = Field(ge=1, description="1-based trial number within the block.")


CatchTrial = Annotated[IcOffWindowCatch | IcOffCatch, Field(discriminator="type")]


class _ConditionBlock(_Model):
    trials: int = Field(ge=1, le=200, description="Number of trials in the block.")
    drop_first: bool = Field(
        True, description="First trial is an adaptation trial dropped from analysis (§2.3.1)."
    )
    duration_s: float | None = Field(
        None, gt=0, description="Trial duration, s; defaults to task.trial_duration_s."
    )


class UncoupledBlock(_ConditionBlock):
    """UNCOUPLED: the leg alone, IMU on the ankle, no torque."""

    kind: Literal["uncoupled"] = "uncoupled"


class BaselineBlock(_ConditionBlock):
    """BASELINE: exoskeleton coupled with I_c = 0 (a pure inertia of I_arm + I_e^d)."""

    kind: Literal["baseline"] = "baseline"


class AssistBlock(_ConditionBlock):
    """ASSIST: exoskeleton with inertia compensation I_c < 0, with catch trials."""

    kind: Literal["assist"] = "assist"
    I_c: Literal["calibrated"] | float = Field(
        "calibrated",
        description="I_c for the block, kg·m² (negative), or 'calibrated' for the value the "
        "calibration block yields.",
    )
    catch: list[CatchTrial] = Field(default_factory=list, description="Catch trials.")


class CalibrationBlock(_Model):
    """Ramp of increasingly negative I_c until the subject reports difficulty reversing (§2.3.1).

    Defaults are not given by the paper; they are chosen so that the ramp passes the paper's
    range of -0.12 to -0.15 kg·m² after about a minute of swinging.
    """

    kind: Literal["calibration"] = "calibration"
    I_c_start_kgm2: float = Field(-0.02, le=0, description="First I_c of the ramp, kg·m².")
    I_c_step_kgm2: float = Field(-0.01, lt=0, description="Change of I_c per step, kg·m² (< 0).")
    dwell_s: Seconds = Field(5.0, description="Time at each I_c step, s.")
    I_c_limit_kgm2: float = Field(
        -0.20, lt=0, description="Most negative I_c of the ramp; reaching it ends calibration."
    )
    trial_duration_s: Seconds = Field(15.0, description="Duration of a calibration trial, s.")


Block = Annotated[
    UncoupledBlock | BaselineBlock | CalibrationBlock | AssistBlock, Field(discriminator="kind")
]


class ControllerSettings(_Model):
    """Admittance controller and inertia compensator (§2.2) and the worker's safety limits."""

    I_e_d_kgm2: float = Field(
        0.035, gt=0, le=1, description="Virtual inertia of the admittance model, kg·m² (paper)."
    )
    cutoff_hz: float = Field(
        4.0, gt=0, le=50, description="Butterworth cutoff on the acceleration feedback, Hz."
    )
    filter_order: int = Field(4, ge=1, le=8, description="Butterworth order (paper: 4).")
    torque_limit_Nm: float = Field(
        20.0, gt=0, le=20, description="Torque limit, N·m; the rig's own limit caps it."
    )
    angle_min_rad: float = Field(-1.0, description="Soft angle limit (flexion side), rad.")
    angle_max_rad: float = Field(1.4, description="Soft angle limit (extension side), rad.")
    velocity_limit_rad_s: float = Field(12.0, gt=0, description="Velocity limit, rad/s.")
    I_c_limit_kgm2: float = Field(
        -0.20,
        lt=0,
        description="Most negative I_c this protocol may command, kg·m²; no less than "
        f"{IC_HARD_LIMIT_KGM2} (the exoskeleton's own net inertia).",
    )


class LegModel(_Model):
    """The subject's lower leg and foot about the knee, for the muscles' torque by inverse
    dynamics (``exotrial-analyze``). A lab measures it, or takes it from the subject's mass and
    height with Winter's table (Winter 2009, Table 4.1: shank and foot 0.061 of the mass, their
    centre of mass 0.606 and radius of gyration 0.735 of their length from the knee)."""

    I_h_kgm2: float = Field(gt=0, le=2, description="Leg inertia about the knee, kg·m².")
    b_h_Nms: float = Field(0.25, ge=0, description="Passive knee damping, N·m·s/rad.")
    k_h_Nm: float = Field(0.5, ge=0, description="Passive knee stiffness, N·m/rad.")
    k_grav_Nm: float = Field(gt=0, description="Leg gravity m·g·l, N·m/rad.")
    brace_k_Nm: float | None = Field(
        None, gt=0, description="The ankle brace's stiffness between leg and arm, N·m/rad "
        "(strap and soft tissue; measured, e.g., from the leg-brace mode's frequency). None: "
        "the brace is taken as rigid, which puts the 6-10 Hz leg-brace mode into the muscles' "
        "torque (docs/data.md, \"Work and torque\").")
    brace_b_Nms: float = Field(3.0, ge=0, description="The brace's damping, N·m·s/rad.")


class EmgSettings(_Model):
    """How ``exotrial-analyze`` makes the EMG's envelope and normalises it."""

    band_hz: tuple[float, float] = Field(
        (20.0, 450.0), description="Band-pass of the raw EMG, Hz (4th-order Butterworth, zero "
        "phase; SENIAM's recommended 20-450 Hz).")
    lowpass_hz: float = Field(6.0, gt=0, description="Low-pass of the rectified EMG, Hz "
                              "(4th-order Butterworth, zero phase).")
    normalise_to: Literal["UNCOUPLED", "BASELINE", "ASSIST", "none"] = Field(
        "BASELINE", description="Each muscle's envelope is divided by its reference: the "
        "subject's mean over this condition's complete trials of the statistic below; 'none' "
        "keeps the amplifier's units.")
    statistic: Literal["peak", "mean"] = Field(
        "peak", description="The reference's statistic of each reference trial's envelope.")


class AnalysisSettings(_Model):
    """What the analysis needs beyond the recorded signals."""

    leg: LegModel | None = Field(
        None, description="The subject's leg model; without it the simulated subject's own "
        "(simulated rig), else one from Winter's table for the paper's subjects' mean build "
        "(76.5 kg, 1.78 m); the manifest and the report say which.")
    emg: EmgSettings = Field(default_factory=EmgSettings)


class Protocol(_Model):
    """A whole session: metadata, task, preferred-velocity step, blocks in order, controller."""

    name: str = Field(min_length=1, description="Protocol name.")
    version: str = Field(min_length=1, description="Protocol version, e.g. '1.0'.")
    description: str = Field("", description="Free text for the researchers.")
    task: TaskSettings = Field(default_factory=TaskSettings)
    preferred_velocity: PreferredVelocity = Field(default_factory=PreferredVelocity)
    blocks: list[Block] = Field(min_length=1, description="Blocks, run in this order.")
    controller: ControllerSettings = Field(default_factory=ControllerSettings)
    analysis: AnalysisSettings = Field(default_factory=AnalysisSettings)

    @model_validator(mode="after")
    def _semantics(self, info: ValidationInfo) -> Protocol:
        if info.context and info.context.get("defer_semantics"):
            return self  # the loader runs them itself, to locate each problem in the file
        problems = semantic_problems(self)
        if problems:
            raise ValueError("; ".join(f"{_dotted(loc)}: {msg}" for loc, msg, _e, _f in problems))
        return self


def _dotted(loc: tuple) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


SemanticProblem = tuple[tuple, str, str, str]  # (loc, message, expected, found)


def semantic_problems(p: Protocol) -> list[SemanticProblem]:
    """Cross-field checks; each problem carries the field location it is about."""
    out: list[SemanticProblem] = []
    limit = p.controller.I_c_limit_kgm2
    if limit < IC_HARD_LIMIT_KGM2:
        out.append(
            (
                ("controller", "I_c_limit_kgm2"),
                "beyond the hard safety limit",
                f">= {IC_HARD_LIMIT_KGM2}",
                str(limit),
            )
        )
    if p.controller.angle_min_rad >= p.controller.angle_max_rad:
        out.append(
            (("controller", "angle_min_rad"), "must be below angle_max_rad", "min < max", "")
        )
    seen_calibration = False
    for i, block in enumerate(p.blocks):
        if isinstance(block, CalibrationBlock):
            out += _calibration_problems(i, block, limit, seen_calibration)
            seen_calibration = True
        elif isinstance(block, AssistBlock):
            out += _assist_problems(i, block, p, limit, seen_calibration)
    return out


def _calibration_problems(
    i: int, b: CalibrationBlock, limit: float, seen_before: bool
) -> list[SemanticProblem]:
    out: list[SemanticProblem] = []
    if seen_before:
        out.append((("blocks", i, "kind"), "only one calibration block is allowed", "", ""))
    if b.I_c_limit_kgm2 < limit:
        out.append(
            (
                ("blocks", i, "I_c_limit_kgm2"),
                "beyond the safety limit controller.I_c_limit_kgm2",
                f">= {limit}",
                str(b.I_c_limit_kgm2),
            )
        )
    if b.I_c_start_kgm2 < b.I_c_limit_kgm2:
        out.append(
            (
                ("blocks", i, "I_c_start_kgm2"),
                "ramp starts beyond its own limit",
                f">= {b.I_c_limit_kgm2}",
                str(b.I_c_start_kgm2),
            )
        )
    return out


def _assist_problems(
    i: int, b: AssistBlock, p: Protocol, limit: float, seen_calibration: bool
) -> list[SemanticProblem]:
    out: list[SemanticProblem] = []
    if b.I_c == "calibrated" and not seen_calibration:
        out.append(
            (
                ("blocks", i, "I_c"),
                "'calibrated' needs a calibration block before this ASSIST block",
                "a calibration block earlier, or a number",
                "calibrated",
            )
        )
    if isinstance(b.I_c, float):
        if b.I_c >= 0:
            out.append((("blocks", i, "I_c"), "I_c must be negative in ASSIST", "< 0", str(b.I_c)))
        elif b.I_c < limit:
            out.append(
                (("blocks", i, "I_c"), "beyond the safety limit", f">= {limit}", str(b.I_c))
            )
    duration = b.duration_s or p.task.trial_duration_s
    seen: set[int] = set()
    for j, c in enumerate(b.catch):
        loc = ("blocks", i, "catch", j)
        if c.trial > b.trials:
            out.append(
                (loc + ("trial",), "catch trial outside its block", f"1..{b.trials}", str(c.trial))
            )
        if c.trial in seen:
            out.append((loc + ("trial",), "duplicate catch trial number", "", str(c.trial)))
        seen.add(c.trial)
        if isinstance(c, IcOffWindowCatch):
            out += _window_problems(loc, c, duration)
    return out


def _window_problems(loc: tuple, c: IcOffWindowCatch, duration: float) -> list[SemanticProblem]:
    out: list[SemanticProblem] = []
    if c.t_off_s <= c.t_on_s:
        out.append(
            (loc + ("t_off_s",), "window ends before it starts", f"> {c.t_on_s}", str(c.t_off_s))
        )
    if c.duration_s < duration:
        out.append(
            (
                loc + ("duration_s",),
                "an extended catch trial is shorter than the standard trial",
                f">= {duration}",
                str(c.duration_s),
            )
        )
    if c.t_off_s > c.duration_s:
        out.append(
            (
                loc + ("t_off_s",),
                "catch window outside the trial",
                f"<= duration_s ({c.duration_s})",
                str(c.t_off_s),
            )
        )
    return out
