"""The simulated drive's electronic data sheet (EDS, CiA 306), written by the project.

The simulated drive (:mod:`exotrial.sim.can_drive`) loads its object dictionary from this file
(objects, access types, defaults) exactly as a real drive's EDS describes a real one, and the
CAN rig checks its start-up against it. It holds the CiA 301 communication objects and the CiA
402 objects the rig uses, in two variants: with 0x6007/0x605A (the host sets what the drive does
when the host is lost) and without them (the drive's own fault reaction, 0x605E, configured and
verified live at commissioning). ``python -m exotrial.sim.drive_eds`` rewrites the bundled
files; tests/test_can.py checks that the committed files are what this module writes.
"""

from __future__ import annotations

import sys
from pathlib import Path

EDS_DIR = Path(__file__).resolve().parent.parent / "bundled" / "eds"
EDS_PATH = EDS_DIR / "exotrial-sim-drive.eds"
#: the same drive without 0x6007 and 0x605A (optional in CiA 402): what it does when the host
#: is lost is its own (a fault, then the 0x605E reaction), as on ZeroErr's eDriver
FAULT_REACTION_EDS_PATH = EDS_DIR / "exotrial-sim-drive-fault-reaction.eds"
WITHOUT = {EDS_PATH: (), FAULT_REACTION_EDS_PATH: (0x6007, 0x605A)}
IDENTITY = {"vendor_id": 0x00EC0001, "product_code": 0x00000402, "revision": 0x00010000}
U8, U16, U32, I8, I16, I32 = 0x0005, 0x0006, 0x0007, 0x0002, 0x0003, 0x0004


def pdo_objects(kind: str, n: int, cob_id: str, mapped: list[str], slots: int) -> list:
    """A PDO's communication and mapping objects (CiA 301): COB-ID and transmission type
    (255, event-driven, until the host writes 1); ``slots`` mapping entries, ``mapped`` set."""
    comm = (0x1400 if kind == "RPDO" else 0x1800) + n - 1
    entries = [(i, f"Mapped object {i}", U32, "rw", (mapped[i - 1] if i <= len(mapped)
                                                      else "0x00000000"), 0)
               for i in range(1, slots + 1)]
    return [(comm, f"{kind}{n} communication parameter", [
                (0, "Highest sub-index supported", U8, "ro", "2", 0),
                (1, f"COB-ID used by {kind}", U32, "rw", cob_id, 0),
                (2, "Transmission type", U8, "rw", "255", 0)]),
            (comm + 0x200, f"{kind}{n} mapping parameter",
             [(0, "Number of mapped objects", U8, "rw", str(len(mapped)), 0)] + entries)]


def identity_object(ident: dict) -> tuple[int, str, list]:
    """0x1018 with the vendor id, product code, revision and serial 1."""
    return (0x1018, "Identity object", [
        (0, "Highest sub-index supported", U8, "ro", "4", 0),
        (1, "Vendor-ID", U32, "ro", f"0x{ident['vendor_id']:08X}", 0),
        (2, "Product code", U32, "ro", f"0x{ident['product_code']:08X}", 0),
        (3, "Revision number", U32, "ro", f"0x{ident['revision']:08X}", 0),
        (4, "Serial number", U32, "ro", "0x00000001", 0)])


#: (index, name, [(sub, name, data type, access, default, PDO-mappable)]); sub None: a variable
OBJECTS: list[tuple[int, str, list]] = [
    (0x1000, "Device type", [(None, "", U32, "ro", "0x00020192", 0)]),
    (0x1001, "Error register", [(None, "", U8, "ro", "0", 0)]),
    (0x1003, "Pre-defined error field", [(0, "Number of errors", U8, "rw", "0", 0)]
     + [(i, f"Standard error field {i}", U32, "ro", "0", 0) for i in range(1, 5)]),
    (0x1016, "Consumer heartbeat time", [(0, "Highest sub-index supported", U8, "ro", "1", 0),
                                         (1, "Consumer heartbeat time 1", U32, "rw", "0", 0)]),
    (0x1017, "Producer heartbeat time", [(None, "", U16, "rw", "0", 0)]),
    identity_object(IDENTITY),
    (0x1029, "Error behaviour", [(0, "Highest sub-index supported", U8, "ro", "1", 0),
                                 (1, "Communication error", U8, "rw", "0", 0)]),
    *pdo_objects("RPDO", 1, "$NODEID+0x200", ["0x60400010"], 2),
    *pdo_objects("TPDO", 1, "$NODEID+0x180", ["0x60410010"], 3),
    *pdo_objects("TPDO", 2, "$NODEID+0x80000280", [], 4),
    (0x3160, "Analog inputs", [  # as maxon's EPOS4: the torque amplifier's output, mV
        (0, "Highest sub-index supported", U8, "ro", "2", 0),
        (1, "Analog input 1 voltage", I16, "ro", "0", 1),
        (2, "Analog input 2 voltage", I16, "ro", "0", 1)]),
    (0x6007, "Abort connection option code", [(None, "", I16, "rw", "1", 0)]),
    (0x603F, "Error code", [(None, "", U16, "ro", "0", 1)]),
    (0x6040, "Controlword", [(None, "", U16, "rw", "0", 1)]),
    (0x6041, "Statusword", [(None, "", U16, "ro", "0", 1)]),
    (0x605A, "Quick stop option code", [(None, "", I16, "rw", "2", 0)]),
    (0x605E, "Fault reaction option code", [(None, "", I16, "rw", "2", 0)]),
    (0x6060, "Modes of operation", [(None, "", I8, "rw", "0", 0)]),
    (0x6061, "Modes of operation display", [(None, "", I8, "ro", "0", 1)]),
    (0x6064, "Position actual value", [(None, "", I32, "ro", "0", 1)]),
    (0x6071, "Target torque", [(None, "", I16, "rw", "0", 1)]),
    (0x6077, "Torque actual value", [(None, "", I16, "ro", "0", 1)]),
    (0x60C2, "Interpolation time period", [
        (0, "Highest sub-index supported", U8, "ro", "2", 0),
        (1, "Interpolation time period value", U8, "rw", "1", 0),
        (2, "Interpolation time index", I8, "rw", "-3", 0)]),
    (0x6502, "Supported drive modes", [(None, "", U32, "ro", "0x00000380", 0)]),  # CSP CSV CST
]


def _entry(section: str, name: str, dtype: int, access: str, default: str, pdo: int) -> str:
    return (f"[{section}]\nParameterName={name}\nObjectType=0x7\nDataType=0x{dtype:04X}\n"
            f"AccessType={access}\nDefaultValue={default}\nPDOMapping={pdo}\n")


def eds_text(path: Path = EDS_PATH) -> str:
    """The EDS written at ``path`` (one of ``WITHOUT``'s), as CiA 306 lays it out."""
    objects = [o for o in OBJECTS if o[0] not in WITHOUT[path]]
    return render(path.name, objects, IDENTITY, "exotrial's simulated CiA 402 knee-exoskeleton "
                  "drive", "Simulated CiA 402 drive", (1, 2))


def render(name: str, objects: list, ident: dict, description: str, product: str,
           pdos: tuple[int, int]) -> str:
    """An EDS (CiA 306) of these objects: file and device information, object lists, one
    section per object and sub-index."""
    head = (f"[FileInfo]\nFileName={name}\nFileVersion=1\nFileRevision=0\n"
            f"EDSVersion=4.0\nDescription={description}\n"
            "CreatedBy=exotrial\n\n[DeviceInfo]\nVendorName=exotrial (simulated)\n"
            f"VendorNumber=0x{ident['vendor_id']:08X}\nProductName={product}\n"
            f"ProductNumber=0x{ident['product_code']:08X}\n"
            f"RevisionNumber=0x{ident['revision']:08X}\nOrderCode=\n"
            + "".join(f"BaudRate_{b}={int(b == 1000)}\n"
                      for b in (10, 20, 50, 125, 250, 500, 800, 1000))
            + "SimpleBootUpMaster=0\nSimpleBootUpSlave=1\nGranularity=8\n"
            "DynamicChannelsSupported=0\nGroupMessaging=0\n"
            f"NrOfRXPDO={pdos[0]}\nNrOfTXPDO={pdos[1]}\n"
            "LSS_Supported=0\n\n[DummyUsage]\n"
            + "".join(f"Dummy000{i}=0\n" for i in range(1, 8)) + "\n[Comments]\nLines=0\n\n")
    mandatory = [0x1000, 0x1001, 0x1018]
    optional = [i for i, _, _ in objects if i < 0x2000 and i not in mandatory]
    profile = [i for i, _, _ in objects if i >= 0x6000]
    maker = [i for i, _, _ in objects if 0x2000 <= i < 0x6000]
    lists = ""
    for title, indices in (("MandatoryObjects", mandatory),
                           ("OptionalObjects", optional + profile)):
        lists += f"[{title}]\nSupportedObjects={len(indices)}\n"
        lists += "".join(f"{n}=0x{i:04X}\n" for n, i in enumerate(indices, 1)) + "\n"
    lists += f"[ManufacturerObjects]\nSupportedObjects={len(maker)}\n"
    lists += "".join(f"{n}=0x{i:04X}\n" for n, i in enumerate(maker, 1)) + "\n"
    body = ""
    for index, name, entries in objects:
        if entries[0][0] is None:
            _, _, dtype, access, default, pdo = entries[0]
            body += _entry(f"{index:04X}", name, dtype, access, default, pdo) + "\n"
            continue
        body += f"[{index:04X}]\nParameterName={name}\nObjectType=0x9\nSubNumber={len(entries)}\n\n"
        for sub, sub_name, dtype, access, default, pdo in entries:
            body += _entry(f"{index:04X}sub{sub}", sub_name, dtype, access, default, pdo) + "\n"
    return head + lists + body


if __name__ == "__main__":
    EDS_DIR.mkdir(parents=True, exist_ok=True)
    for target in WITHOUT:
        target.write_text(eds_text(target), encoding="utf-8")
        print(f"wrote {target}", file=sys.stderr)
