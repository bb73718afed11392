"""SpeechInput backends: ``text`` (a queue), ``wav`` (WAV files) and ``microphone``.

All follow the HAL contract: ``listen(timeout_s)`` starts and returns at once, ``poll()``
returns the :class:`Heard` once there is one. Beside every listen, and for what the person
says out of turn (``interject``), a stop spotter listens for "stop" and calls ``on_stop``. Silence is reported, not hidden: when the timeout
passes with nothing said, ``poll()`` returns ``Heard(text="", confidence=0.0,
source="timeout")``. Time comes from ``clock`` (seconds), so a lockstep run can pass sim time.
"""

from __future__ import annotations

import collections
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hardware.audio.engines import Engine
from hardware.audio.local import LocalDevice
from hardware.audio.spotter import HOP_S as SPOT_HOP_S
from hardware.audio.spotter import StopSpotter
from hardware.audio.wavio import AudioFileError, read_wav
from hardware.interfaces import (
    ConnectionFailed,
    DeviceFault,
    HardwareError,
    Heard,
    SpeechInput,
)

SPOT_OPEN_TIMEOUT_S = 2.0  # the stop spotter's capture opens within this, or says why later

Clock = Callable[[], float]


def timeout_heard() -> Heard:
    """What ``poll()`` returns when nobody spoke before the timeout."""
    return Heard("", 0.0, 0.0, "timeout")


class _Base(LocalDevice, SpeechInput):
    def __init__(self, clock: Clock | None = None) -> None:
        self._clock = clock or time.monotonic
        self._deadline: float | None = None
        self._result: Heard | None = None
        self._vocabulary: list[str] = []
        self._context: str | None = None
        self._spotter = StopSpotter()
        self._on_stop: Callable[[Heard], None] | None = None

    def _stop(self) -> None:
        self.cancel()

    def on_stop(self, callback: Callable[[Heard], None]) -> None:
        self._on_stop = callback

    def interject(self, entry) -> bool:
        self._check()
        return self._stop_heard(self._spot(entry))

    def _spot(self, entry) -> Heard | None:
        """The stop spotter on an entry (text, ``{"say": ...}``, ``{"audio": path}`` or a
        :class:`Heard`)."""
        if isinstance(entry, Heard):
            return self._spotter.in_text(entry.text)
        if isinstance(entry, str):
            return self._spotter.in_text(entry)
        if isinstance(entry, dict) and "say" in entry:
            return self._spotter.in_text(str(entry["say"]))
        if isinstance(entry, dict) and "audio" in entry:
            try:
                pcm, _ = read_wav(entry["audio"])
            except AudioFileError as exc:
                raise DeviceFault(str(exc)) from None
            return self._spotter.in_audio(pcm)
        return None

    def _stop_heard(self, heard: Heard | None) -> bool:
        if heard is not None and self._on_stop is not None:
            self._on_stop(heard)
        return heard is not None

    def set_vocabulary(self, words: list[str]) -> None:
        self._vocabulary = list(words)

    def set_context(self, expecting: str | None) -> None:
        from hardware.audio.grammar import CONTEXTS

        if expecting is not None and expecting not in CONTEXTS:
            raise ValueError(f"unknown speech context {expecting!r} "
                             f"(allowed: {', '.join(CONTEXTS)})")
        self._context = expecting

    def _warm_up_engine(self) -> None:
        """Load the speech engine's model now, so the first listen does not wait for it."""
        if hasattr(self.engine, "warm_up"):
            try:
                self.engine.warm_up()
            except ConnectionFailed:
                raise
            except Exception as exc:  # noqa: BLE001 - vendor load errors
                raise ConnectionFailed(f"{self.name}: speech engine failed to load: "
                                       f"{exc}") from None

    def _decode_in_worker(self, capture: Callable[[], Any]) -> None:
        """Capture and decode in a worker thread: ``capture()`` returns the 16 kHz PCM to
        decode, or a ``Heard`` (a timeout) to report as it is."""
        engine, vocab, context = self.engine, list(self._vocabulary), self._context
        spotted: list[Heard] = []

        def job() -> Heard:
            pcm = capture()
            if isinstance(pcm, Heard):
                return pcm
            stop = self._spotter.in_audio(pcm)  # beside the recogniser, on the same audio
            if stop is not None:
                spotted.append(stop)
            self._prime(engine, vocab, context)
            return engine.recognize(pcm)

        self._worker = _Worker(job)
        self._worker.spotted = spotted

    def _collect(self, worker: _Worker) -> Heard | None:
        """The result of a finished decoding ``worker`` (its error as DeviceFault); None while
        it still runs."""
        if worker.thread.is_alive():
            return None
        self._worker = None
        for stop in worker.spotted:  # reported here, in the caller's thread and tick
            self._stop_heard(stop)
        if isinstance(worker.error, AudioFileError):
            raise DeviceFault(str(worker.error))
        if worker.error is not None:
            raise DeviceFault(f"{self.name}: {worker.error}")
        self._result = worker.result
        return self._result

    def _prime(self, engine: Engine, vocabulary: list[str], context: str | None) -> None:
        """Give the engine the table's words and the dialogue's context before decoding."""
        engine.set_vocabulary(vocabulary)
        set_context = getattr(engine, "set_context", None)  # optional for an engine
        if set_context is not None:
            set_context(context)

    def cancel(self) -> None:
        self._deadline = None
        self._result = None


class TextSpeechInput(_Base):
    """Utterances typed in the console or scripted by a scenario, one per ``listen``.

    Entries are strings, ``{"say": text}``, ``{"silent": True}`` (the listen times out),
    ``{"audio": path}`` (decoded with ``engine``) or a :class:`Heard` (passed on as it is). When the queue is empty every listen is
    silent, unless ``wait_for_input`` (the console) keeps it open until ``feed`` is called.
    """

    name = "speech_in.text"

    def __init__(self, entries: list | None = None, clock: Clock | None = None,
                 engine: Engine | None = None, wait_for_input: bool = False) -> None:
        super().__init__(clock)
        self._queue: collections.deque = collections.deque(entries or [])
        self._lock = threading.Lock()
        self._engine = engine
        self._wait = wait_for_input
        self._current = None
        self._listening = False

    def feed(self, entry) -> None:
        """Add an utterance (thread-safe; the console's input box calls this). A stop is not
        queued for the next listen: the stop spotter hears it at once."""
        if isinstance(entry, (str, Heard)) or (isinstance(entry, dict) and "say" in entry):
            if self._stop_heard(self._spot(entry)):
                return
        with self._lock:
            self._queue.append(entry)

    def pending(self) -> int:
        with self._lock:
            return len(self._queue)

    def clear(self) -> None:
        """Forget what was fed but not heard yet, and stop listening."""
        with self._lock:
            self._queue.clear()
        self.cancel()

    @property
    def listening(self) -> bool:
        return self._listening

    def seconds_left(self) -> float | None:
        """Until the listen under way times out (None when not listening)."""
        if not self._listening or self._deadline is None:
            return None
        return max(0.0, self._deadline - self._clock())

    def keep_open(self, seconds: float) -> None:
        """The listen under way times out no sooner than ``seconds`` from now (the person
        is still speaking: the console's operator is typing)."""
        if self._listening and self._deadline is not None:
            self._deadline = max(self._deadline, self._clock() + seconds)

    def listen(self, timeout_s: float) -> None:
        self._check()
        self._deadline = self._clock() + max(0.0, timeout_s)
        self._result = None
        self._listening = True
        self._current = None

    def _take(self):
        with self._lock:
            return self._queue.popleft() if self._queue else None

    def poll(self) -> Heard | None:
        self._check()
        if self._result is not None:
            return self._result
        if not self._listening:
            return None
        if self._current is None:
            self._current = self._take()
            if self._current is None and not self._wait:
                self._current = {"silent": True}
        entry = self._current
        if entry is None or (isinstance(entry, dict) and entry.get("silent")):
            if self._deadline is not None and self._clock() >= self._deadline:
                self._finish(timeout_heard())
            return self._result
        self._finish(self._entry_to_heard(entry))
        return self._result

    def _finish(self, heard: Heard) -> None:
        self._result = heard
        self._listening = False

    def _entry_to_heard(self, entry) -> Heard:
        if isinstance(entry, Heard):  # heard elsewhere (a microphone): as it is
            return entry
        if isinstance(entry, str):
            return Heard(entry, 1.0, 0.0, "text")
        if isinstance(entry, dict) and "say" in entry:
            return Heard(str(entry["say"]), 1.0, 0.0, "text")
        if isinstance(entry, dict) and "audio" in entry:
            if self._engine is None:
                raise DeviceFault("an audio entry needs a speech engine (backend 'text' has none)")
            pcm, _ = read_wav(entry["audio"])
            self._prime(self._engine, self._vocabulary, self._context)
            return self._engine.recognize(pcm)
        raise DeviceFault(f"unknown dialogue entry {entry!r}")

    def cancel(self) -> None:
        super().cancel()
        self._listening = False
        self._current = None


class _Worker:
    """Runs one blocking job in a daemon thread; the result (or error) is collected by poll."""

    def __init__(self, fn: Callable[[], Heard]) -> None:
        self.result: Heard | None = None
        self.error: Exception | None = None
        self.cancelled = False
        self.spotted: list[Heard] = []  # stops the spotter heard in the same audio
        self.thread = threading.Thread(target=self._run, args=(fn,), daemon=True)
        self.thread.start()

    def _run(self, fn: Callable[[], Heard]) -> None:
        try:
            self.result = fn()
        except Exception as exc:  # noqa: BLE001 - handed to poll(), raised as a HAL error
            self.error = exc


class WavSpeechInput(_Base):
    """Each ``listen`` takes the next WAV file from ``files`` and decodes it in a worker
    thread; no files left means silence. ``None`` in the list is a silent turn."""

    name = "speech_in.wav"

    def __init__(self, engine: Engine, files: list[str | Path | None] | None = None,
                 clock: Clock | None = None) -> None:
        super().__init__(clock)
        self.engine = engine
        self._files: collections.deque = collections.deque(files or [])
        self._worker: _Worker | None = None

    def add_file(self, path: str | Path | None) -> None:
        self._files.append(path)

    def connect(self) -> None:
        self._warm_up_engine()
        super().connect()

    def listen(self, timeout_s: float) -> None:
        self._check()
        self._deadline = self._clock() + max(0.0, timeout_s)
        self._result = None
        path = self._files.popleft() if self._files else None
        if path is None:
            self._worker = None
            return
        self._decode_in_worker(lambda: read_wav(path)[0])

    def poll(self) -> Heard | None:
        self._check()
        if self._result is not None:
            return self._result
        w = self._worker
        if w is None:
            if self._deadline is not None and self._clock() >= self._deadline:
                self._result = timeout_heard()
                self._deadline = None
            return self._result
        return self._collect(w)

    def cancel(self) -> None:
        super().cancel()
        if self._worker is not None:
            self._worker.cancelled = True
        self._worker = None


class MicrophoneSpeechInput(_Base):
    """A microphone through ``sounddevice`` (PortAudio, Debian's libportaudio2; with an audio
    server such as PulseAudio or PipeWire, its default source). ``connect`` calibrates
    SpeechRecognition's energy threshold on ``calibrate_s`` of ambient noise; each ``listen``
    waits up to ``timeout_s`` of audio for a phrase, takes at most ``phrase_limit_s`` of it
    (SpeechRecognition's endpointing) and decodes it with ``engine``. ``device_index`` is a
    PortAudio device index, a substring of a device name, or None for the default input.
    Without PortAudio or an input device ``connect`` raises ConnectionFailed with the reason,
    so the caller can fall back to typed input; a device that stops delivering audio makes
    ``poll()`` raise DeviceFault within seconds.

    Between listens the microphone stays open for the stop spotter's stream
    (:class:`~hardware.audio.spotter.StopStream`: a window every quarter second, when the
    last quarter second was louder than the calibrated energy threshold); it reports a stop
    through ``on_stop``, from its own thread."""

    name = "speech_in.microphone"

    def __init__(self, engine: Engine, device_index: int | str | None = None,
                 calibrate_s: float = 1.0, phrase_limit_s: float = 8.0,
                 clock: Clock | None = None) -> None:
        super().__init__(clock)
        self.engine = engine
        self.device_index = device_index
        self.calibrate_s = calibrate_s
        self.phrase_limit_s = phrase_limit_s
        self._sd = None
        self._device: tuple[int, str, int] | None = None  # PortAudio index, name, sample rate
        self._recognizer = None
        self._worker: _Worker | None = None
        self._source = None  # the capture running for the current listen
        self._between: tuple | None = None  # (source, thread) of the spotter between listens

    def connect(self) -> None:
        try:
            import speech_recognition as sr

            from hardware.audio import capture
        except ImportError as exc:
            raise ConnectionFailed(f"{self.name}: needs the SpeechRecognition package "
                                   f"({exc})") from None
        try:
            sd = capture.portaudio()
            device = capture.find_input(sd, self.device_index)
            rec = sr.Recognizer()
            with capture.SoundDeviceSource(sd, device[0], device[2]) as source:
                rec.adjust_for_ambient_noise(source, duration=self.calibrate_s)
        except HardwareError as exc:
            raise ConnectionFailed(f"{self.name}: {exc}") from None
        self._warm_up_engine()
        self._sd, self._device, self._recognizer = sd, device, rec
        super().connect()
        self._spot_between_listens()

    def _stop(self) -> None:
        self._end_capture()
        self._end_spotting()

    def on_stop(self, callback: Callable[[Heard], None]) -> None:
        super().on_stop(callback)
        self._spot_between_listens()

    def _spot_between_listens(self) -> None:
        """Open the microphone for the stop spotter until the next listen (once someone
        wants to hear of a stop)."""
        if self._between is not None or not self._connected or self._on_stop is None:
            return
        from hardware.audio.capture import SoundDeviceSource

        index, _, rate = self._device
        source = SoundDeviceSource(self._sd, index, rate)
        opened = threading.Event()
        thread = threading.Thread(target=self._spot, args=(source, rate, opened), daemon=True,
                                  name="stop spotter")
        self._between = (source, thread)
        thread.start()
        # from here on a stop is heard: a word said as this returns is not half missed
        opened.wait(SPOT_OPEN_TIMEOUT_S)

    def _end_spotting(self) -> None:
        if self._between is not None:
            source, thread = self._between
            self._between = None
            source.stop()
            thread.join(5.0)

    def _spot(self, source, rate: int, opened: threading.Event) -> None:
        import numpy as np

        hop = int(SPOT_HOP_S * rate)
        stream = self._spotter.stream()
        try:
            with source:
                opened.set()
                while True:
                    chunk = np.frombuffer(source.read(hop), "<i2")
                    loud = float(np.sqrt(np.mean(chunk.astype(float) ** 2)))
                    if rate != 16000:
                        n = int(len(chunk) * 16000 / rate)
                        chunk = np.interp(np.linspace(0, len(chunk) - 1, n),
                                          np.arange(len(chunk)), chunk).astype(np.int16)
                    heard = stream.feed(chunk, loud >= self._recognizer.energy_threshold)
                    if heard is not None:
                        self._stop_heard(heard)
        except HardwareError:
            return  # stopped for a listen, or the device went quiet: the next listen says so
        finally:
            opened.set()

    def read(self) -> dict:
        self._check()
        index, name, rate = self._device
        return {"device": f"{index} {name}", "sample_rate_hz": rate,
                "energy_threshold": round(self._recognizer.energy_threshold, 1)}

    def listen(self, timeout_s: float) -> None:
        self._check()
        self._end_capture()
        self._end_spotting()  # one capture at a time: the listen's own spots beside it
        import speech_recognition as sr

        from hardware.audio.capture import SoundDeviceSource

        rec, (index, _, rate) = self._recognizer, self._device
        source = self._source = SoundDeviceSource(self._sd, index, rate)
        def capture():
            import numpy as np

            try:
                with source:
                    audio = rec.listen(source, timeout=max(timeout_s, 0.1),
                                       phrase_time_limit=self.phrase_limit_s)
            except sr.WaitTimeoutError:
                return timeout_heard()
            return np.frombuffer(audio.get_raw_data(convert_rate=16000, convert_width=2), "<i2")

        self._decode_in_worker(capture)

    def poll(self) -> Heard | None:
        self._check()
        if self._result is not None:
            return self._result
        if self._worker is None:
            return None
        try:
            heard = self._collect(self._worker)
        except HardwareError:
            self._spot_between_listens()
            raise
        if heard is not None:
            self._spot_between_listens()
        return heard

    def cancel(self) -> None:
        self._end_capture()
        self._spot_between_listens()

    def _end_capture(self) -> None:
        super().cancel()
        if self._source is not None:
            self._source.stop()  # the capture thread ends at its next read; its result is dropped
        self._source = None
        self._worker = None
