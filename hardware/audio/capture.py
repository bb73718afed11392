"""Microphone capture through ``sounddevice`` (PortAudio; Debian's libportaudio2), as a
SpeechRecognition ``AudioSource`` so that ``Recognizer.adjust_for_ambient_noise`` and
``Recognizer.listen`` calibrate and endpoint it.

Every PortAudio call runs under a time limit and a stalled device raises instead of blocking:
errors are ``ConnectionFailed`` (while connecting) or ``DeviceFault`` with one clear message.
"""

from __future__ import annotations

import queue
import threading
from typing import Self

import speech_recognition as sr

from hardware.interfaces import ConnectionFailed, DeviceFault

RATE = 16000  # what the engines decode; another device rate is converted by AudioData
CHUNK = 1024  # frames per read, as sr.Microphone
CALL_TIMEOUT_S = 5.0  # PortAudio initialisation, opening or closing a stream
STALL_S = 2.0  # no audio for this long while capturing: the device stopped delivering

_PA_LOCK = threading.Lock()  # PortAudio is initialised, opened and closed by one thread at once
_open_streams = 0

NO_SERVER = ("no audio input device: is an audio server (PulseAudio/PipeWire) running? "
             "(`pactl info` should answer; without one PortAudio sees no microphone)")


def _bounded(fn, what: str, timeout_s: float = CALL_TIMEOUT_S):
    """``fn()`` in a daemon thread, waited for at most ``timeout_s``; TimeoutError after."""
    box: dict = {}

    def run() -> None:
        try:
            box["value"] = fn()
        except BaseException as exc:  # noqa: BLE001 - re-raised in the caller's thread
            box["error"] = exc

    thread = threading.Thread(target=run, name=f"portaudio: {what}", daemon=True)
    thread.start()
    thread.join(timeout_s)
    if thread.is_alive():
        raise TimeoutError(f"PortAudio did not answer within {timeout_s:g} s ({what})")
    if "error" in box:
        raise box["error"]
    return box.get("value")


def portaudio():
    """The ``sounddevice`` module with PortAudio freshly initialised, so that an audio server
    started after the first import is seen (PortAudio lists devices once, at initialisation;
    the first import initialises it too, which blocks while an audio server does not answer)."""

    def load():
        import sounddevice as sd

        with _PA_LOCK:
            if _open_streams == 0:
                sd._terminate()  # sounddevice's documented way to re-scan the devices
                sd._initialize()
        return sd

    try:
        return _bounded(load, "initialising")
    except TimeoutError as exc:
        raise ConnectionFailed(f"{exc}: does the audio server answer (`pactl info`)?") from None
    except ImportError:
        raise ConnectionFailed("needs the sounddevice package (pip install sounddevice)") from None
    except OSError as exc:  # sounddevice's way of saying "no libportaudio"
        raise ConnectionFailed("no PortAudio library: install Debian's libportaudio2 "
                               f"(sounddevice: {exc})") from None
    except Exception as exc:  # noqa: BLE001 - sounddevice.PortAudioError
        raise ConnectionFailed(f"PortAudio failed to start: {exc}") from None


def find_input(sd, wanted: int | str | None) -> tuple[int, str, int]:
    """``(index, name, sample_rate)`` of the input device ``wanted``: a PortAudio index, a
    substring of a device name, or None for the default input."""
    def find():
        with _PA_LOCK:
            return _find_input(sd, wanted)

    try:
        return _bounded(find, "looking for the input device")
    except TimeoutError as exc:
        raise ConnectionFailed(f"{exc}: does the audio server answer (`pactl info`)?") from None


def _find_input(sd, wanted: int | str | None) -> tuple[int, str, int]:
    inputs = [d for d in sd.query_devices() if d["max_input_channels"] > 0]
    if not inputs:
        raise ConnectionFailed(NO_SERVER)
    try:
        info = sd.query_devices(wanted, kind="input")
    except (ValueError, sd.PortAudioError):
        names = ", ".join(f"{d['index']} {d['name']!r}" for d in inputs)
        what = "the default input" if wanted is None else f"input device {wanted!r}"
        raise ConnectionFailed(f"no {what}; inputs are {names}") from None
    if info["max_input_channels"] < 1:
        raise ConnectionFailed(f"device {wanted!r} ({info['name']}) has no input")
    index = info["index"]
    try:
        sd.check_input_settings(index, channels=1, dtype="int16", samplerate=RATE)
        rate = RATE
    except (ValueError, sd.PortAudioError):
        rate = int(info["default_samplerate"])
    return index, info["name"], rate


class SoundDeviceSource(sr.AudioSource):
    """One capture session (``with source:``) of mono int16 audio from a PortAudio input.
    ``source.stream.read(n)`` returns ``n`` frames as bytes, or raises DeviceFault when the
    device delivers nothing for ``STALL_S`` or when ``stop()`` was called."""

    SAMPLE_WIDTH = 2
    CHUNK = CHUNK

    def __init__(self, sd, device: int, sample_rate: int) -> None:
        self._sd, self.device, self.SAMPLE_RATE = sd, device, sample_rate
        self.stream = None
        self._pa = None
        self._queue: queue.Queue = queue.Queue()
        self._buffer = bytearray()

    def _callback(self, indata, frames, time_info, status) -> None:
        self._queue.put(bytes(indata))

    def __enter__(self) -> Self:
        def start():
            global _open_streams
            with _PA_LOCK:
                pa = self._sd.RawInputStream(device=self.device, samplerate=self.SAMPLE_RATE,
                                             channels=1, dtype="int16", blocksize=CHUNK,
                                             callback=self._callback)
                _open_streams += 1
                try:
                    pa.start()
                except BaseException:
                    self._close(pa)
                    raise
                return pa

        try:
            self._pa = _bounded(start, "opening the microphone")
        except (TimeoutError, self._sd.PortAudioError) as exc:
            raise DeviceFault(f"the microphone could not be opened: {exc}") from None
        self.stream = self  # SpeechRecognition reads ``source.stream.read(CHUNK)``
        return self

    def read(self, n_frames: int) -> bytes:
        need = n_frames * self.SAMPLE_WIDTH
        while len(self._buffer) < need:
            try:
                data = self._queue.get(timeout=STALL_S)
            except queue.Empty:
                raise DeviceFault(f"the microphone stopped delivering audio (nothing for "
                                  f"{STALL_S:g} s)") from None
            if data is None:
                raise DeviceFault("capture stopped")
            self._buffer += data
        out = bytes(self._buffer[:need])
        del self._buffer[:need]
        return out

    def stop(self) -> None:
        """Make a pending ``read`` (in another thread) end at once."""
        self._queue.put(None)

    @staticmethod
    def _close(pa) -> None:
        """Close a stream (``_PA_LOCK`` held)."""
        global _open_streams
        try:
            pa.abort()
            pa.close()
        finally:
            _open_streams -= 1

    def __exit__(self, *exc) -> None:
        pa, self._pa, self.stream = self._pa, None, None
        if pa is None:
            return

        def close():
            with _PA_LOCK:
                self._close(pa)

        try:
            _bounded(close, "closing the microphone")
        except (TimeoutError, self._sd.PortAudioError):
            pass  # the stream is lost either way; the error that ended the capture matters
