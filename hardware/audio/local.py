"""Connection state of the speech devices: they live in this process, so there is no link to
open; connecting is a flag, and disconnecting first stops what the device is doing."""

from __future__ import annotations

from hardware.interfaces import DeviceNotConnected


class LocalDevice:
    """``connect``/``disconnect``/``is_connected`` for a device of this process; subclasses
    say how to stop (``_stop``) and call ``_check()`` before each command."""

    name: str
    _connected = False

    def connect(self) -> None:
        self._connected = True

    def disconnect(self) -> None:
        if self._connected:
            self._stop()
        self._connected = False

    @property
    def is_connected(self) -> bool:
        return self._connected

    def _check(self) -> None:
        if not self._connected:
            raise DeviceNotConnected(f"{self.name} is not connected")

    def _stop(self) -> None:
        """End what the device is doing (a listen, a sentence) before it disconnects."""
