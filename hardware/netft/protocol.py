"""The ATI Net F/T wire formats, shared by the driver and the emulator.

RDT (Raw Data Transfer) over UDP, port 49152, every field big-endian:

- request, 8 bytes: ``uint16 header (0x1234)``, ``uint16 command``, ``uint32 sample count``
  (0 = stream until told to stop);
- record, 36 bytes: ``uint32 rdt_sequence``, ``uint32 ft_sequence``, ``uint32 status``, then
  ``int32 Fx Fy Fz Tx Ty Tz`` in counts. Force = counts / counts-per-force, torque = counts /
  counts-per-torque, in the units the sensor is configured for (``scfgfu``/``scfgtu``).

Calibration and configuration come from ``http://<sensor>/netftapi2.xml`` (``cfgcpf``,
``cfgcpt``, ``scfgfu``, ``scfgtu``, ``comrdtrate`` ...). The RDT output rate is set through the
sensor's web configuration, ``http://<sensor>/comm.cgi?comrdtrate=<Hz>``.
"""

from __future__ import annotations

import struct
import xml.etree.ElementTree as ET
from dataclasses import dataclass

RDT_PORT = 49152
RDT_HEADER = 0x1234
CMD_STOP = 0x0000
CMD_START_REALTIME = 0x0002  # high-speed real-time streaming, one record per packet
CMD_START_BUFFERED = 0x0003
CMD_SET_BIAS = 0x0042  # hardware bias; the driver tares in software instead

REQUEST = struct.Struct(">HHI")
RECORD = struct.Struct(">IIIiiiiii")
INT32_MAX = 2**31 - 1
SEQ_MOD = 2**32

# a value in the sensor's unit times this factor gives newtons / newton-metres
FORCE_UNITS_TO_N = {"N": 1.0, "kN": 1000.0, "lbf": 4.4482216152605, "klbf": 4448.2216152605,
                    "kgf": 9.80665, "gf": 0.00980665, "g": 0.00980665}
TORQUE_UNITS_TO_NM = {"N-m": 1.0, "Nm": 1.0, "N-mm": 0.001, "kN-m": 1000.0,
                      "lbf-in": 0.112984829027617, "lbf-ft": 1.3558179483314,
                      "kgf-cm": 0.0980665, "kgf-m": 9.80665, "gf-cm": 9.80665e-5}


@dataclass(frozen=True)
class Record:
    """One decoded RDT record; ``counts`` are the raw Fx Fy Fz Tx Ty Tz."""

    rdt_sequence: int
    ft_sequence: int
    status: int
    counts: tuple[int, int, int, int, int, int]


class MalformedPacket(ValueError):
    """A datagram that is not one RDT record."""


def pack_request(command: int, sample_count: int = 0) -> bytes:
    return REQUEST.pack(RDT_HEADER, command, sample_count)


def unpack_request(data: bytes) -> tuple[int, int]:
    """``(command, sample_count)`` of a request; ``MalformedPacket`` when it is not one."""
    if len(data) != REQUEST.size:
        raise MalformedPacket(f"request of {len(data)} bytes, expected {REQUEST.size}")
    header, command, count = REQUEST.unpack(data)
    if header != RDT_HEADER:
        raise MalformedPacket(f"request header 0x{header:04x}, expected 0x{RDT_HEADER:04x}")
    return command, count


def pack_record(rdt_sequence: int, ft_sequence: int, status: int,
                counts: tuple[int, ...] | list[int]) -> bytes:
    clipped = [max(-INT32_MAX - 1, min(INT32_MAX, int(c))) for c in counts]
    return RECORD.pack(rdt_sequence % SEQ_MOD, ft_sequence % SEQ_MOD, status % SEQ_MOD,
                       *clipped)


def unpack_record(data: bytes) -> Record:
    if len(data) != RECORD.size:
        raise MalformedPacket(f"record of {len(data)} bytes, expected {RECORD.size}")
    rdt, ft, status, *counts = RECORD.unpack(data)
    return Record(rdt, ft, status, tuple(counts))  # type: ignore[arg-type]


@dataclass(frozen=True)
class Calibration:
    """Counts per newton and per newton-metre, and the sensor's RDT rate when it said."""

    counts_per_force: float
    counts_per_torque: float
    rdt_rate_hz: float | None = None
    force_units: str = "N"
    torque_units: str = "N-m"


def parse_netftapi2(xml_text: str | bytes) -> Calibration:
    """Calibration from a netftapi2.xml document; ``ValueError`` says what is missing.

    ``cfgcpf``/``cfgcpt`` are counts per the configured unit; they are converted to counts
    per newton and per newton-metre with ``scfgfu``/``scfgtu``."""
    try:
        root = ET.fromstring(xml_text)
    except ET.ParseError as exc:
        raise ValueError(f"netftapi2.xml is not XML: {exc}") from None
    values = {el.tag.rsplit("}", 1)[-1].lower(): (el.text or "").strip() for el in root.iter()}

    def number(tag: str) -> float:
        text = values.get(tag)
        if not text:
            raise ValueError(f"netftapi2.xml has no <{tag}>")
        try:
            value = float(text)
        except ValueError:
            raise ValueError(f"netftapi2.xml: <{tag}> is {text!r}, not a number") from None
        if not value > 0:
            raise ValueError(f"netftapi2.xml: <{tag}> must be positive, got {text}")
        return value

    cpf, cpt = number("cfgcpf"), number("cfgcpt")
    fu, tu = values.get("scfgfu", "N") or "N", values.get("scfgtu", "N-m") or "N-m"
    if fu not in FORCE_UNITS_TO_N:
        raise ValueError(f"netftapi2.xml: unknown force unit {fu!r}")
    if tu not in TORQUE_UNITS_TO_NM:
        raise ValueError(f"netftapi2.xml: unknown torque unit {tu!r}")
    rate = None
    if values.get("comrdtrate"):
        rate = number("comrdtrate")
    # counts per unit / (newtons per unit) = counts per newton
    return Calibration(cpf / FORCE_UNITS_TO_N[fu], cpt / TORQUE_UNITS_TO_NM[tu], rate, fu, tu)


def netftapi2_xml(counts_per_force: float, counts_per_torque: float, rdt_rate_hz: float,
                  internal_rate_hz: float = 7000.0, force_units: str = "N",
                  torque_units: str = "N-m", status: int = 0, serial: str = "FT00000") -> str:
    """A netftapi2.xml document as a Net F/T serves it (the subset drivers use)."""
    return (
        '<?xml version="1.0" encoding="utf-8"?>\n<netft>\n'
        f"<setserial>{serial}</setserial>\n<setcfgsel>0</setcfgsel>\n"
        f"<setrate>{internal_rate_hz:g}</setrate>\n"
        f"<runstat>0x{status:08X}</runstat>\n"
        f"<cfgcpf>{counts_per_force:g}</cfgcpf>\n<cfgcpt>{counts_per_torque:g}</cfgcpt>\n"
        f"<scfgfu>{force_units}</scfgfu>\n<scfgtu>{torque_units}</scfgtu>\n"
        "<comrdte>Enabled</comrdte>\n"
        f"<comrdtrate>{rdt_rate_hz:g}</comrdtrate>\n<comrdtbsiz>1</comrdtbsiz>\n"
        "</netft>\n"
    )


def seq_delta(new: int, old: int) -> int:
    """Signed distance from ``old`` to ``new`` on the 32-bit sequence circle."""
    d = (new - old) % SEQ_MOD
    return d - SEQ_MOD if d >= SEQ_MOD // 2 else d
