"""Rig files (YAML): which backend, and the drive's parameters, with located errors."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from canopen.objectdictionary import import_od
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from ..bus.can_settings import CanSettings
from ..bus.sensors.dbc import SensorFileError
from ..bus.sensors.spec import CanopenNode, SensorSource
from ..control.params import DriveModel
from ..protocol.bundled import resolve
from ..protocol.loader import model_vocabulary, read_text, validate_text
from ..sim.truth import PlantTruth
from .lsl_settings import LslSettings


class SimSection(BaseModel):
    """What only the simulated rig has: its plant's truth, where it differs from the model."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    truth: dict[str, float] = Field(
        default_factory=dict, description="Any PlantTruth field (drive fields, brace, sensor "
        "noise) where the simulated plant differs from the `drive:` model, e.g. "
        "{I_arm: 0.23, b_arm: 0.15}. Empty: the plant is the model.")

    @model_validator(mode="after")
    def _known_fields(self) -> SimSection:
        unknown = sorted(set(self.truth) - set(PlantTruth.model_fields))
        if unknown:
            raise ValueError(f"unknown truth field(s) {unknown}; known: "
                             f"{sorted(PlantTruth.model_fields)}")
        return self


class SensorLimits(BaseModel):
    """Where each sensor quantity comes from (CAN rigs: device/sensors/spec.py), how old its
    newest value may be before the loop trips SENSOR_STALE, and how far the sensors may
    disagree with each other before it trips SENSOR_IMPLAUSIBLE."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    torque: SensorSource | None = Field(
        None, description="The torque sensor's source (CAN rigs): {source: can, signal: "
        "MSG.SIG} (a DBC signal), {source: drive, object: '0x3160:01', scale: ...} (a drive "
        "object in TPDO2), {source: canopen, node_id: ..., eds: ..., object: ..., scale: ...} "
        "(a CANopen sensor node). None: exotrial's torque frame (can.torque_frame_id).")
    gyro: SensorSource | None = Field(
        None, description="The IMU's rate of turn about the knee axis (rad/s after "
        "conversion): any source form, or {source: serial, port: ..., data: rate_of_turn, "
        "axis: z} (an Xsens MTi). None: exotrial's IMU frame.")
    acc: SensorSource | None = Field(
        None, description="imu mode angular: the IMU's angular acceleration (rad/s²). None: "
        "exotrial's IMU frame.")
    acc_t: SensorSource | None = Field(
        None, description="imu mode two_axis_linear: the sensor's x axis (tangential at "
        "imu.mount_deg 0), m/s². None: exotrial's two-axis IMU frame.")
    acc_r: SensorSource | None = Field(
        None, description="imu mode two_axis_linear: the sensor's y axis (radial, outward, "
        "at imu.mount_deg 0), m/s². None: exotrial's two-axis IMU frame.")

    def sources(self) -> dict:
        """The named sources, as plain data (for the worker and the manifest)."""
        return {q: getattr(self, q).model_dump() for q in ("torque", "gyro", "acc", "acc_t",
                                                          "acc_r") if getattr(self, q)}

    torque_max_age_periods: float = Field(
        3.0, gt=0, description="Torque sensor, control periods. One lost frame is tolerated; "
        "three are not: the admittance model would integrate a frozen torque (eq. 1).")
    imu_max_age_periods: float = Field(
        2.5, gt=0, description="IMU, IMU periods (1 / drive.imu_rate_hz): one late or lost "
        "frame is tolerated, a stopped IMU is caught within 12.5 ms at 200 Hz.")
    imu_disagree_max: float = Field(
        4.0, gt=0, description="rad/s²: the IMU's angular acceleration against the encoder's "
        "second difference, both low-passed at 5 Hz. Normal swings of 20 simulated subjects "
        "peak at 1.8 (the IMU's 200 Hz sample-and-hold lag; bench/safety.py): 2.2x margin. "
        "At I_c = -0.15 a 4 rad/s² bias is a 0.6 N·m push.")
    torque_disagree_max: float = Field(
        1.5, gt=0, description="N·m: the torque sensor against the drive model's prediction "
        "J_d θ̈ + b_m θ̇ - τ_m, low-passed at 5 Hz. The simulated rig peaks at 0.06 (its plant "
        "is the model); a real drive adds friction and model error: commissioning "
        "(`exotrial-rig identify`) measures them, set this above their peak.")
    disagree_for_ms: float = Field(
        250.0, gt=0, description="A disagreement must persist this long to trip: longer than "
        "any transient of the 5 Hz filters (~100 ms), short enough that a 0.6 N·m push "
        "cannot move the arm far.")


class ImuSettings(BaseModel):
    """What the rig's IMU delivers: angular acceleration (``angular``, the default) or, as the
    paper's MT9, two linear accelerometer axes in the arm's plane (``two_axis_linear``) that
    the host turns into angular acceleration (device/imu.py)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    mode: Literal["angular", "two_axis_linear"] = Field(
        "angular", description="'angular' (θ̈ in the IMU frame) or 'two_axis_linear' (two "
        "linear axes, gravity and centripetal terms removed with the encoder's angle).")
    radius_m: float | None = Field(
        None, gt=0, description="two_axis_linear: the IMU's distance from the knee axis, m.")
    mount_deg: float = Field(0.0, ge=-180, le=180, description="two_axis_linear: the axes "
                             "turned from (tangential, radial outward), degrees.")

    @model_validator(mode="after")
    def _radius_needed(self) -> ImuSettings:
        if self.mode == "two_axis_linear" and self.radius_m is None:
            raise ValueError("mode two_axis_linear needs radius_m (the IMU's distance from "
                             "the knee axis, m)")
        return self


class RealtimeSettings(BaseModel):
    """The computer that runs the 1 kHz loop (commissioned by `exotrial-rig check`)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    cpu: int | None = Field(
        None, ge=0, description="Pin the worker process to this CPU in real time (keep it "
        "free of other work, e.g. with the kernel's isolcpus), with its memory locked "
        "(mlockall) and the start-up's objects frozen out of the garbage collector, where "
        "permitted. None: the scheduler chooses.")


class RigFile(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str = Field("sim", description="Rig name, recorded with every session.")
    backend: Literal["sim", "can", "can_sim"] = Field(
        "sim", description="'sim' (simulated rig), 'can' (the real rig over CAN) or 'can_sim' "
        "(the CAN code against a simulated CiA 402 drive on a virtual bus: a dry run).")
    drive: DriveModel = Field(default_factory=DriveModel, description="The controller's model "
                              "of the exoskeleton (data sheet, commissioning).")
    sim: SimSection = Field(default_factory=SimSection, description="Simulated rig only.")
    sensors: SensorLimits = Field(default_factory=SensorLimits,
                                  description="Freshness limits of the sensors.")
    imu: ImuSettings = Field(default_factory=ImuSettings,
                             description="What the IMU delivers (angular, or two linear axes).")
    can: CanSettings | None = Field(None, description="CAN settings (backend can, can_sim).")
    realtime: RealtimeSettings = Field(default_factory=RealtimeSettings,
                                       description="The loop's computer: CPU pinning.")
    lsl: LslSettings = Field(default_factory=LslSettings, description="Lab Streaming Layer: "
                             "exotrial's streams out, the lab's EMG or motion capture in.")

    @model_validator(mode="after")
    def _can_needs_settings(self) -> RigFile:
        if self.backend == "can" and self.can is None:
            raise ValueError("backend 'can' needs a 'can:' section (interface, channel, node_id)")
        return self

    @model_validator(mode="after")
    def _simulated_emg_on_a_simulated_rig(self) -> RigFile:
        if self.lsl.simulated_emg is not None and self.backend == "can":
            raise ValueError("lsl.simulated_emg is for simulated rigs (backend sim, can_sim)")
        return self

    def plant_truth(self) -> PlantTruth:
        """The simulated plant: the model with the rig file's ``sim.truth`` overrides."""
        return PlantTruth.from_model(self.drive, **self.sim.truth)

    @model_validator(mode="after")
    def _truth_valid(self) -> RigFile:
        try:  # range checks of every truth field, as for drive:
            self.plant_truth()
        except ValidationError as e:
            bad = "; ".join(f"sim.truth.{'.'.join(map(str, x['loc']))}: {x['msg']}"
                            for x in e.errors())
            raise ValueError(bad) from None
        return self


def rig_schema() -> dict:
    """JSON Schema of rig files, generated from the models (committed as
    ``rigs/rig.schema.json``, for editors' completion as the protocol schema is)."""
    schema = RigFile.model_json_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "exotrial rig file"
    return schema


def looks_like_rig(text: str) -> bool:
    """Whether a YAML file is a rig file, by its content: a mapping whose top-level keys are
    rig-file fields (``backend:``, ``can:``, ``drive:`` ...) and not a protocol's."""
    import yaml

    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError:
        return False
    if not isinstance(data, dict) or not data:
        return False
    keys = set(map(str, data))
    return "backend" in keys or (keys <= set(RigFile.model_fields) and "blocks" not in keys
                                 and bool(keys & {"drive", "can", "sim", "imu", "sensors",
                                                  "realtime"}))


def load_rig(path: str | Path) -> RigFile:
    """Load a rig file (a path, or a bundled rig's name); raise ProtocolError listing every
    problem with file:line:column. A ``can.eds`` path is relative to the rig file; it comes
    back absolute, checked to be a readable EDS."""
    path = resolve("rigs", path)
    return parse_rig(read_text(path, "rig file"), str(path), path.resolve().parent)


def parse_rig(text: str, file: str, base: Path) -> RigFile:
    """A rig file's text (named ``file`` in its problems), its relative paths from ``base``."""
    rig = validate_text(text, file, RigFile, model_vocabulary(RigFile),
                        semantic=lambda r: _eds_problems(r, base) or _sensor_problems(r, base))
    return _absolute(rig, base)


def _absolute(rig: RigFile, base: Path) -> RigFile:
    """Relative paths (the drive's EDS, the DBC, the commissioning record, a sensor node's
    EDS) from the rig file's folder."""
    if rig.can is not None:
        paths = {k: str((base / getattr(rig.can, k)).resolve())
                 for k in ("eds", "commissioned", "dbc") if getattr(rig.can, k)}
        rig = rig.model_copy(update={"can": rig.can.model_copy(update=paths)})
    nodes = {q: src.model_copy(update={"eds": str((base / src.eds).resolve())})
             for q in ("torque", "gyro", "acc", "acc_t", "acc_r")
             if isinstance(src := getattr(rig.sensors, q), CanopenNode)}
    if nodes:
        rig = rig.model_copy(update={"sensors": rig.sensors.model_copy(update=nodes)})
    return rig


def rig_digest(rig: RigFile) -> str:
    """The SHA-256 of what a rig file sets, as validated: every parameter, and each file it
    names (EDS, DBC) by its content. ``can.commissioned`` is left out (the record is named in
    the rig file after commissioning), and so are the files' places (a study folder may
    move). Commissioning records it; the safety report compares it: any parameter edited
    since commissioning changes it."""
    import hashlib
    import json

    def canonical(value):
        if isinstance(value, dict):
            return {k: canonical(v) for k, v in value.items()}
        if isinstance(value, list | tuple):
            return [canonical(v) for v in value]
        if isinstance(value, str) and value.startswith("/") and Path(value).is_file():
            return "sha256:" + hashlib.sha256(Path(value).read_bytes()).hexdigest()
        return value

    data = rig.model_dump(mode="json")
    if data.get("can"):
        data["can"].pop("commissioned", None)
    text = json.dumps(canonical(data), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def read_record(path: str | Path) -> dict:
    """A commissioning record (`exotrial-rig check --out`): JSON with the drive's identity."""
    import json

    record = json.loads(Path(path).read_text(encoding="utf-8"))
    if not isinstance(record, dict) or "drive_identity" not in record:
        raise ValueError("not a commissioning record of exotrial-rig check (no drive_identity)")
    return record


def _eds_problems(rig: RigFile, base: Path) -> list[tuple]:
    """The EDS named in the rig file must exist and parse (canopen's own EDS reader); so must
    the commissioning record it names."""
    if rig.can is None:
        return []
    problems = []
    if rig.can.commissioned:
        record = base / rig.can.commissioned
        expected = "the JSON record `exotrial-rig check --out DIR` wrote, relative to the rig file"
        try:
            read_record(record)
        except (OSError, ValueError) as e:
            if not record.is_file():  # a missing file: the path looked for, not "found"
                problems.append((("can", "commissioned"), f"no such file (looked for "
                                 f"{record})", expected, ""))
            else:
                problems.append((("can", "commissioned"), f"not readable ({e})", expected,
                                 str(record)))
    if not rig.can.eds:
        return problems
    return problems + _eds_problem(rig.can.eds, rig.can.node_id, base)


def sensor_plan(rig: RigFile):
    """The rig's sensor plan (device/sensors/plan.py) from a loaded rig file (paths absolute);
    None for a simulated rig. SensorFileError says what to fix."""
    if rig.backend == "sim":
        if rig.sensors.sources():
            raise SensorFileError("sensors: sources are for CAN rigs (backend can or can_sim); "
                                  "the simulated rig has its own sensors", ("backend",))
        return None
    from ..bus.sensors.plan import build_plan
    from ..sim.drive_eds import EDS_PATH

    can = rig.can or CanSettings()
    eds = can.eds or (str(EDS_PATH) if rig.backend == "can_sim" else None)
    od = import_od(eds, can.node_id) if eds else None
    named = {q: getattr(rig.sensors, q) for q in rig.sensors.sources()}
    return build_plan(can, named, rig.imu.mode == "two_axis_linear", od)


def _sensor_problems(rig: RigFile, base: Path) -> list[tuple]:
    """Each sensor description must resolve: the DBC parses, its messages and signals exist,
    units convert, objects are in their EDS and mappable, TPDOs within 64 bits."""
    try:
        plan = sensor_plan(_absolute(rig, base))
    except SensorFileError as e:
        return [(e.loc or ("sensors",), str(e), "a sensor the rig can decode (docs/rigs.md: "
                 "'Connecting your sensors')", "")]
    return _cycle_problems(rig, plan) if plan is not None else []


def _cycle_problems(rig: RigFile, plan) -> list[tuple]:
    """A DBC's cycle time (GenMsgCycleTime) must be the IMU's rate the loop expects
    (drive.imu_rate_hz sets its freshness limit), and a torque frame's at most the period."""
    out = []
    imu_ms = 1000.0 / rig.drive.imu_rate_hz
    for m in plan.messages.values():
        cycle = getattr(m.message, "cycle_time", None)
        if not cycle or not rig.can or not rig.can.dbc:
            continue
        if m.group == "imu" and abs(cycle / imu_ms - 1) > 0.1:
            out.append((("drive", "imu_rate_hz"), f"{m.name} is sent every {cycle} ms "
                        f"(GenMsgCycleTime in the DBC) but drive.imu_rate_hz is "
                        f"{rig.drive.imu_rate_hz:g} ({imu_ms:g} ms)",
                        f"imu_rate_hz: {1000.0 / cycle:g}", str(rig.drive.imu_rate_hz)))
        elif m.group == "torque" and cycle > 1.0:
            out.append((("sensors", "torque"), f"{m.name} is sent every {cycle} ms: the "
                        "admittance model needs the torque every period (1 ms)",
                        "a torque frame on every SYNC", f"{cycle} ms"))
    return out


def _eds_problem(eds_name: str, node_id: int, base: Path) -> list[tuple]:
    eds = base / eds_name
    expected = "an EDS or DCF file (CiA 306), relative to the rig file"
    if not eds.is_file():
        return [(("can", "eds"), f"no such EDS file (looked for {eds})", expected, "")]
    try:
        import_od(str(eds), node_id)
    except Exception as e:  # noqa: BLE001 - any parse failure is the file's problem
        return [(("can", "eds"), f"not a readable EDS ({type(e).__name__}: {e})", expected,
                 str(eds))]
    return []
