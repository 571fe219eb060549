"""The simulated CANopen sensor node's EDS: a one-channel measuring amplifier after CiA 404
(device type 0x194), written by the project as the drive's is (sim/drive_eds.py).

Its process value is offered three ways, each PDO-mappable, as such devices do: CiA 404's
0x7130 "AI input PV" (INTEGER16) and 0x6130 (REAL32), and CiA 401's 0x6401 "Read analogue
input 16-bit". ``python -m exotrial.sim.sensor_eds`` rewrites the bundled file; tests check
the committed file is what this module writes.
"""

from __future__ import annotations

import sys

from .drive_eds import EDS_DIR, I16, U8, U16, U32, identity_object, pdo_objects, render

AMPLIFIER_EDS = EDS_DIR / "exotrial-sim-amplifier.eds"
IDENTITY = {"vendor_id": 0x00EC0001, "product_code": 0x00000404, "revision": 0x00010000}
REAL32 = 0x0008

OBJECTS: list[tuple[int, str, list]] = [
    (0x1000, "Device type", [(None, "", U32, "ro", "0x00010194", 0)]),
    (0x1001, "Error register", [(None, "", U8, "ro", "0", 0)]),
    (0x1017, "Producer heartbeat time", [(None, "", U16, "rw", "0", 0)]),
    identity_object(IDENTITY),
    *pdo_objects("TPDO", 1, "$NODEID+0x180", ["0x71300110"], 4),
    (0x6130, "AI input PV", [(0, "Highest sub-index supported", U8, "ro", "1", 0),
                             (1, "AI input PV 1", REAL32, "ro", "0", 1)]),
    (0x6401, "Read analogue input 16-bit", [(0, "Highest sub-index supported", U8, "ro",
                                             "1", 0),
                                            (1, "Analogue input 1", I16, "ro", "0", 1)]),
    (0x7130, "AI input PV", [(0, "Highest sub-index supported", U8, "ro", "1", 0),
                             (1, "AI input PV 1", I16, "ro", "0", 1)]),
]


def eds_text() -> str:
    return render(AMPLIFIER_EDS.name, OBJECTS, IDENTITY, "exotrial's simulated measuring "
                  "amplifier (CiA 404)", "Simulated measuring amplifier", (0, 1))


if __name__ == "__main__":
    AMPLIFIER_EDS.parent.mkdir(parents=True, exist_ok=True)
    AMPLIFIER_EDS.write_text(eds_text(), encoding="utf-8")
    print(f"wrote {AMPLIFIER_EDS}", file=sys.stderr)
