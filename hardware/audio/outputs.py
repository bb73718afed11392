"""SpeechOutput backends: ``pyttsx3`` (espeak-ng) and ``console``.

``say()`` returns at once; the sentence is synthesised and played in a worker thread, can be
interrupted, and ``progress()`` tells when it is done. With a ``clock`` (sim time, seconds) a
sentence lasts a time proportional to its length on that clock, so lockstep runs stay
deterministic whatever the audio does.

pyttsx3 traps handled here: ``save_to_file`` never resets its file name (a later ``say`` would
overwrite the last file), so we never call ``say`` and reset the name after each file; it prints
"Audio saved to ..." on stdout, which we silence; and its ``say`` plays through ``aplay`` and
fails silently without a sound device, so we play the file ourselves and fall back to console
output when there is no sound card or playback fails.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import TextIO

from hardware.audio.local import LocalDevice
from hardware.interfaces import (
    ConnectionFailed,
    DeviceFault,
    SpeechOutput,
    SpeechProgress,
)

Clock = Callable[[], float]
WORDS_PER_S = 2.5  # ~150 words per minute, espeak-ng's default pace
MIN_SENTENCE_S = 0.4

_PYTTSX3_LOCK = threading.Lock()  # espeak-ng is one per process; serialise every call


def speech_duration_s(text: str, words_per_s: float = WORDS_PER_S) -> float:
    """How long saying ``text`` takes, in seconds (used for sim time)."""
    return max(MIN_SENTENCE_S, len(text.split()) / words_per_s)


def sound_device_available() -> tuple[bool, str]:
    """Whether audio can be played here, with the reason when not."""
    if shutil.which("aplay") is None:
        return False, "aplay not found (alsa-utils not installed)"
    try:
        cards = Path("/proc/asound/cards").read_text()
    except OSError:
        cards = ""
    if not cards.strip() or "no soundcards" in cards:
        return False, "no sound card"
    return True, ""


def _pyttsx3_engine():
    """The process's pyttsx3 espeak engine, with its stdout chatter silenced."""
    try:
        import pyttsx3
        import pyttsx3.drivers.espeak as espeak_driver
    except (ImportError, OSError, RuntimeError) as exc:
        raise ConnectionFailed(
            f"espeak-ng is not available ({exc}); install espeak-ng and libespeak-ng1") from None
    espeak_driver.print = lambda *a, **k: None  # "Audio saved to ..." on stdout
    try:
        return pyttsx3.init("espeak")
    except Exception as exc:  # noqa: BLE001 - pyttsx3 raises anything when espeak is absent
        raise ConnectionFailed(
            f"espeak-ng is not available ({exc}); install espeak-ng and libespeak-ng1") from None


def synthesize_wav(text: str, path: str | Path, voice: str | None = None,
                   rate_wpm: int | None = None, pitch: int | None = None) -> Path:
    """Write ``text`` as speech to the WAV file ``path`` (22.05 kHz): with the espeak-ng
    command line, which is exact and repeatable, or, without it, pyttsx3 (which applies voice
    and rate asynchronously, so a clip can come out in the previous clip's rate, and can drop
    the end of a sentence). ``pitch``: espeak-ng's 0-99 (the command line only)."""
    import shutil
    import subprocess

    path = Path(path)
    exe = shutil.which("espeak-ng")
    if exe:
        cmd = [exe, "-w", str(path)] + (["-v", voice] if voice else []) + \
            (["-s", str(int(rate_wpm))] if rate_wpm else []) + \
            (["-p", str(int(pitch))] if pitch is not None else []) + ["--", text]
        try:
            done = subprocess.run(cmd, capture_output=True, text=True, timeout=60, check=False)
        except (OSError, subprocess.TimeoutExpired) as exc:
            raise DeviceFault(f"espeak-ng failed: {exc}") from None
        if done.returncode != 0:
            raise DeviceFault(f"espeak-ng failed: {done.stderr.strip() or done.returncode}")
        if not path.is_file() or path.stat().st_size <= 44:
            raise DeviceFault(f"unknown voice {voice!r}?" if voice else
                              f"speech synthesis wrote no audio to {path}")
        return path
    with _PYTTSX3_LOCK:
        engine = _pyttsx3_engine()
        if voice:
            try:
                engine.setProperty("voice", voice)
            except ValueError as exc:
                raise DeviceFault(f"unknown voice {voice!r}: {exc}") from None
        if rate_wpm:
            engine.setProperty("rate", int(rate_wpm))
        if path.exists():
            path.unlink()
        engine.save_to_file(text, str(path))
        engine.runAndWait()
        driver = getattr(getattr(engine, "proxy", None), "_driver", None)
        if driver is not None and hasattr(driver, "_save_file"):
            driver._save_file = None  # the trap: it would otherwise stick for the next call
    if not path.is_file() or path.stat().st_size <= 44:
        raise DeviceFault(f"speech synthesis wrote no audio to {path}")
    return path


class _SpeechBase(LocalDevice, SpeechOutput):
    def __init__(self, clock: Clock | None = None) -> None:
        self._clock = clock
        self._lock = threading.Lock()
        self._progress = SpeechProgress(done=True)
        self._started = 0.0
        self._duration = 0.0
        self._interrupt = threading.Event()
        self.spoken: list[str] = []  # every sentence said, for tests and run records

    def _stop(self) -> None:
        self.interrupt()

    def _begin(self, text: str) -> None:
        self._check()
        self.interrupt()
        self._interrupt = threading.Event()
        with self._lock:
            self._progress = SpeechProgress(done=False, text=text)
        self._started = self._clock() if self._clock else 0.0
        self._duration = speech_duration_s(text)
        self.spoken.append(text)

    def _sim_done(self) -> bool:
        return self._clock is not None and self._clock() - self._started >= self._duration

    def progress(self) -> SpeechProgress:
        self._check()
        with self._lock:
            p = self._progress
            if not p.done and self._clock is not None and self._sim_done():
                # Sim time decides; the audio (if any) goes on in the background.
                p = self._progress = SpeechProgress(True, False, p.text, list(p.errors))
            return SpeechProgress(p.done, p.interrupted, p.text, list(p.errors))

    def interrupt(self) -> None:
        self._interrupt.set()
        with self._lock:
            if not self._progress.done:
                p = self._progress
                self._progress = SpeechProgress(True, True, p.text, list(p.errors))


class ConsoleSpeechOutput(_SpeechBase):
    """Writes ``robot: <sentence>`` to a stream; done at once (or after the sentence's
    duration on ``clock``)."""

    name = "speech_out.console"

    def __init__(self, stream: TextIO | None = None, clock: Clock | None = None,
                 prefix: str = "robot: ") -> None:
        super().__init__(clock)
        self.stream = stream
        self.prefix = prefix

    def say(self, text: str) -> None:
        self._begin(text)
        stream = self.stream if self.stream is not None else sys.stdout
        if stream is not False:
            print(f"{self.prefix}{text}", file=stream, flush=True)
        if self._clock is None:
            with self._lock:
                self._progress = SpeechProgress(True, False, text)


class Pyttsx3SpeechOutput(_SpeechBase):
    """espeak-ng through pyttsx3, played with ``aplay``. Without espeak-ng, a sound card or
    working playback it falls back to console output when ``fallback`` is true (the default),
    recording why in ``warnings``; with ``fallback`` false it raises ConnectionFailed."""

    name = "speech_out.pyttsx3"

    def __init__(self, voice: str | None = None, rate_wpm: int | None = None,
                 fallback: bool = True, clock: Clock | None = None,
                 stream: TextIO | None = None) -> None:
        super().__init__(clock)
        self.voice = voice
        self.rate_wpm = rate_wpm
        self.fallback = fallback
        self.console = ConsoleSpeechOutput(stream=stream, clock=None)
        self.audio = False  # True when sentences are really played
        self.warnings: list[str] = []
        self._thread: threading.Thread | None = None
        self._player: subprocess.Popen | None = None

    def connect(self) -> None:
        reason = ""
        try:
            with _PYTTSX3_LOCK:
                _pyttsx3_engine()
        except ConnectionFailed as exc:
            reason = str(exc)
        if not reason:
            ok, why = sound_device_available()
            reason = "" if ok else why
        if reason:
            if not self.fallback:
                raise ConnectionFailed(f"{self.name}: {reason}")
            self.warnings.append(f"{reason}: speaking on the console instead")
            self.audio = False
        else:
            self.audio = True
        self.console.connect()
        super().connect()

    def read(self) -> dict:
        return {"audio": self.audio, "warnings": list(self.warnings)}

    def say(self, text: str) -> None:
        self._begin(text)
        if not self.audio:
            self.console.say(text)
            if self._clock is None:
                with self._lock:
                    self._progress = SpeechProgress(True, False, text)
            return
        stop = self._interrupt
        self._thread = threading.Thread(target=self._speak, args=(text, stop), daemon=True)
        self._thread.start()

    def _speak(self, text: str, stop: threading.Event) -> None:
        errors: list[str] = []
        fd, tmp = tempfile.mkstemp(suffix=".wav", prefix="handover-say-")
        os.close(fd)
        try:
            synthesize_wav(text, tmp, self.voice, self.rate_wpm)
            if not stop.is_set():
                self._player = subprocess.Popen(["aplay", "-q", tmp], stdout=subprocess.DEVNULL,
                                                stderr=subprocess.PIPE)
                while self._player.poll() is None:
                    if stop.wait(0.02):
                        self._player.terminate()
                        break
                rc = self._player.wait()
                err = self._player.stderr.read().decode(errors="replace").strip()
                if rc != 0 and not stop.is_set():
                    errors.append(f"aplay failed ({rc}): {err or 'no output'}")
        except (DeviceFault, ConnectionFailed, OSError) as exc:
            errors.append(str(exc))
        finally:
            Path(tmp).unlink(missing_ok=True)
        if errors:
            # Playback failed (often silently in pyttsx3 itself): say it on the console and
            # stop trying audio for the rest of the session.
            self.audio = False
            self.warnings.extend(errors)
            self.console.say(text)
        with self._lock:
            if not self._progress.done and (self._clock is None or self._sim_done()):
                self._progress = SpeechProgress(True, stop.is_set(), text, errors)
            else:
                self._progress.errors.extend(errors)

    def interrupt(self) -> None:
        super().interrupt()
        player = self._player
        if player is not None and player.poll() is None:
            player.terminate()

    def save(self, text: str, path: str | Path) -> Path:
        """Write ``text`` to a WAV file instead of playing it (``handover say --out``)."""
        return synthesize_wav(text, path, self.voice, self.rate_wpm)

    def wait(self, timeout_s: float = 30.0) -> SpeechProgress:
        """Block until the sentence is done (CLI use only; behaviours poll ``progress``)."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            p = self.progress()
            if p.done:
                return p
            time.sleep(0.02)
        self.interrupt()
        return self.progress()
