"""ATI Net F/T: the RDT driver (``NetFTSensor``) and a protocol emulator (``RDTEmulator``)."""

from __future__ import annotations

from hardware.netft.driver import NetFTSensor, NetFTStats
from hardware.netft.protocol import RDT_PORT

__all__ = ["RDT_PORT", "NetFTSensor", "NetFTStats"]
