"""WAV files in and out, checked: recognisers get 16 kHz mono 16-bit PCM or a clear error."""

from __future__ import annotations

import wave
from pathlib import Path

import numpy as np

RATE_HZ = 16000
MIN_RATE_HZ = 8000  # below this speech is unintelligible to every engine here
MAX_RATE_HZ = 192000
MIN_DURATION_S = 0.05


class AudioFileError(ValueError):
    """A WAV file that cannot be used; the message names the file and the reason."""


def resample(pcm: np.ndarray, rate_in: int, rate_out: int = RATE_HZ) -> np.ndarray:
    """Polyphase resampling of int16 PCM (scipy when present, else linear interpolation)."""
    if rate_in == rate_out or pcm.size == 0:
        return pcm.astype(np.int16, copy=False)
    x = pcm.astype(np.float32)
    try:
        from math import gcd

        from scipy.signal import resample_poly

        g = gcd(rate_in, rate_out)
        y = resample_poly(x, rate_out // g, rate_in // g)
    except ImportError:  # pragma: no cover - scipy is a project dependency
        n = round(len(x) * rate_out / rate_in)
        y = np.interp(np.linspace(0, len(x) - 1, n), np.arange(len(x)), x)
    return np.clip(np.round(y), -32768, 32767).astype(np.int16)


def read_wav(path: str | Path, rate_out: int = RATE_HZ) -> tuple[np.ndarray, float]:
    """Read ``path`` as mono int16 PCM at ``rate_out`` Hz; returns (samples, duration in s).

    Raises AudioFileError for a missing, unreadable, empty, non-PCM or absurd-rate file; any
    other sample rate from 8 to 192 kHz is resampled, several channels are averaged.
    """
    p = Path(path)
    if not p.is_file():
        raise AudioFileError(f"{p}: no such file")
    if p.stat().st_size == 0:
        raise AudioFileError(f"{p}: empty file (0 bytes)")
    try:
        with wave.open(str(p), "rb") as w:
            channels, width, rate = w.getnchannels(), w.getsampwidth(), w.getframerate()
            comp = w.getcomptype()
            raw = w.readframes(w.getnframes())
    except (wave.Error, EOFError, OSError) as exc:
        raise AudioFileError(f"{p}: not a readable WAV file ({exc})") from None
    if comp != "NONE":
        raise AudioFileError(f"{p}: compressed WAV ({comp}); need uncompressed PCM")
    if not MIN_RATE_HZ <= rate <= MAX_RATE_HZ:
        raise AudioFileError(
            f"{p}: sample rate {rate} Hz is unusable (need {MIN_RATE_HZ}..{MAX_RATE_HZ} Hz, "
            f"ideally {RATE_HZ} Hz)")
    if width not in (1, 2, 4):
        raise AudioFileError(f"{p}: {8 * width}-bit samples not supported (need 8, 16 or 32)")
    usable = len(raw) - len(raw) % (width * channels)
    if width == 1:
        data = (np.frombuffer(raw[:usable], np.uint8).astype(np.int32) - 128) << 8
    elif width == 2:
        data = np.frombuffer(raw[:usable], "<i2").astype(np.int32)
    else:
        data = np.frombuffer(raw[:usable], "<i4").astype(np.int64) >> 16
    if channels > 1:
        data = data.reshape(-1, channels).mean(axis=1)
    duration = len(data) / rate
    if duration < MIN_DURATION_S:
        raise AudioFileError(f"{p}: no audio ({len(data)} samples, {duration * 1000:.0f} ms)")
    pcm = np.clip(data, -32768, 32767).astype(np.int16)
    return resample(pcm, rate, rate_out), duration


def write_wav(path: str | Path, pcm: np.ndarray, rate: int = RATE_HZ) -> None:
    """Write mono int16 PCM."""
    with wave.open(str(path), "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(rate)
        w.writeframes(np.asarray(pcm, dtype="<i2").tobytes())
