"""The rig file's ``sensors:`` forms: where each quantity the loop uses comes from.

Quantities: ``torque`` (the torque sensor, N·m), ``gyro`` (the IMU's rate of turn about the
knee axis, rad/s), ``acc`` (its angular acceleration, rad/s², ``imu: angular``) or ``acc_t`` /
``acc_r`` (its two in-plane linear axes, m/s², ``imu: two_axis_linear``: the sensor's x and y
axes, which are the tangential and the radial axis when ``imu.mount_deg`` is 0). A quantity the
rig file does not name comes from the project's own frames (``exotrial-sensors.dbc``).
"""

from __future__ import annotations

import re
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

QUANTITIES = ("torque", "gyro", "acc", "acc_t", "acc_r")
#: what each quantity measures, for unit conversion and range checks
KIND = {"torque": "torque", "gyro": "angular_rate", "acc": "angular_acceleration",
        "acc_t": "linear_acceleration", "acc_r": "linear_acceleration"}
OBJECT_RE = re.compile(r"^0x([0-9A-Fa-f]{4})(?::([0-9A-Fa-f]{1,2}))?$")


def parse_object(text: str) -> tuple[int, int]:
    """'0x3160:01' -> (0x3160, 1); '0x6077' -> (0x6077, 0)."""
    m = OBJECT_RE.match(text.strip())
    if not m:
        raise ValueError(f"{text!r} is not an object: write it as 0xIIII:SS (index and "
                         "sub-index in hex), e.g. \"0x3160:01\"")
    return int(m.group(1), 16), int(m.group(2) or "0", 16)


class _Source(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class CanSignal(_Source):
    """A signal of a frame the DBC (``can.dbc``) describes, decoded with cantools' layout."""

    source: Literal["can"]
    signal: str = Field(description="MESSAGE.SIGNAL in the DBC.")
    counter: str | None = Field(
        None, description="The message counter signal (SIGNAL of the same message, or "
        "MESSAGE.SIGNAL): frames of one sample are assembled only when their counters agree; "
        "a repeated or skipped counter is stale data.")
    status: str | None = Field(
        None, description="A status/validity signal (SIGNAL or MESSAGE.SIGNAL): the value is "
        "invalid (stale) unless it reads one of `valid`.")
    valid: list[int] = Field([0], description="The raw status values that mean valid.")
    unit: str | None = Field(
        None, description="The signal's unit where the DBC gives none (or gives it wrongly); "
        "otherwise the DBC's unit string is converted to SI.")
    scale: float = Field(1.0, description="Applied after conversion to SI: value = scale · "
                         "SI + offset (e.g. -1 for an axis mounted the other way; N·m per V "
                         "for a torque amplifier's voltage).")
    offset: float = Field(0.0, description="Added after scale, in the quantity's SI unit.")


class DriveObject(_Source):
    """An object of the drive's EDS (e.g. an analog input) mapped into TPDO2 by the start-up
    and read on every SYNC with the position."""

    source: Literal["drive"]
    object: str = Field(description="Index:sub-index in hex, e.g. \"0x3160:01\" (EPOS4: "
                        "analog input 1 voltage, mV).")
    scale: float = Field(description="SI units per raw count: value = scale · raw + offset.")
    offset: float = Field(0.0, description="Added after scale, in the quantity's SI unit.")
    stuck_ms: float | None = Field(
        50.0, gt=0, description="The same raw value for this long is a frozen input (stale): "
        "a live analog reading carries noise. None: never.")

    _object = field_validator("object")(lambda cls, v: (parse_object(v), v)[1])


class CanopenNode(DriveObject):
    """A sensor that is a CANopen node itself (e.g. a measuring amplifier, CiA 404): its TPDO1
    configured to carry ``object`` on every SYNC, its heartbeat watched like the drive's."""

    source: Literal["canopen"]  # type: ignore[assignment]
    node_id: int = Field(ge=1, le=127, description="The sensor node's id.")
    eds: str = Field(description="The node's EDS (CiA 306), relative to the rig file.")
    heartbeat_ms: int = Field(100, ge=10, description="Its heartbeat producer time (0x1017); "
                              "three missed beats are a fault.")


class SerialMti(_Source):
    """An Xsens MTi on a serial port (Xbus MTData2 packets), read with pyserial."""

    source: Literal["serial"]
    port: str = Field(description="The serial port, e.g. /dev/ttyUSB0.")
    baudrate: int = Field(921600, gt=0, description="Bit/s, as the MTi is configured.")
    data: Literal["rate_of_turn", "acceleration"] = Field(
        description="The MTData2 item: rate_of_turn (XDI 0x8020, rad/s) or acceleration "
        "(XDI 0x4020, m/s²).")
    axis: Literal["x", "y", "z"] = Field(description="The sensor axis.")
    scale: float = Field(1.0, description="value = scale · SI (e.g. -1 for an axis mounted "
                         "the other way).")


SensorSource = Annotated[CanSignal | DriveObject | CanopenNode | SerialMti,
                         Field(discriminator="source")]
