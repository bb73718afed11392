"""The room a voice is heard in, for ``handover bench dialogue``: additive noise at a given
signal-to-noise ratio (white, pink, babble made of other synthesised speech, a fan's hum),
reverberation (a synthetic room impulse response: a direct path, then exponentially decaying
noise of the room's RT60), an 8 kHz telephone band, and clipping. 16 kHz mono int16 in and out,
numpy only, every random draw from the generator passed in, so a condition is the same audio
for the same seed.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

RATE_HZ = 16000
FULL_SCALE = 32767.0


def _power(x: np.ndarray) -> float:
    return float(np.mean(np.square(x, dtype=np.float64))) + 1e-12


def _shaped(n: int, rng: np.random.Generator, gain) -> np.ndarray:
    """White noise of ``n`` samples shaped in frequency by ``gain(f_hz)``."""
    spectrum = np.fft.rfft(rng.standard_normal(n))
    f = np.fft.rfftfreq(n, 1.0 / RATE_HZ)
    return np.fft.irfft(spectrum * gain(f), n)


def white(n: int, rng: np.random.Generator, sources: Sequence[np.ndarray] = ()) -> np.ndarray:
    return rng.standard_normal(n)


def pink(n: int, rng: np.random.Generator, sources: Sequence[np.ndarray] = ()) -> np.ndarray:
    """1/f power: the hiss of a room's ventilation and electronics."""
    return _shaped(n, rng, lambda f: 1.0 / np.sqrt(np.maximum(f, 20.0)))


def fan(n: int, rng: np.random.Generator, sources: Sequence[np.ndarray] = ()) -> np.ndarray:
    """A fan: the blade rate's hum and its harmonics over low-passed rumble."""
    t = np.arange(n) / RATE_HZ
    base = rng.uniform(45.0, 120.0)
    hum = sum(np.sin(2 * np.pi * base * k * t + rng.uniform(0, 2 * np.pi)) / k
              for k in range(1, 6))
    rumble = _shaped(n, rng, lambda f: 1.0 / (1.0 + (f / 300.0) ** 2))
    return hum / np.sqrt(_power(hum)) + 0.7 * rumble / np.sqrt(_power(rumble))


def babble(n: int, rng: np.random.Generator, sources: Sequence[np.ndarray] = ()) -> np.ndarray:
    """Other people talking: three to five other utterances (``sources``), each at a random
    offset and loudness, looped to fill ``n`` samples."""
    if not sources:
        raise ValueError("babble needs other speech to mix")
    out = np.zeros(n)
    for _ in range(int(rng.integers(3, 6))):
        s = np.asarray(sources[int(rng.integers(len(sources)))], dtype=np.float64)
        s = np.tile(s, n // max(len(s), 1) + 2)
        start = int(rng.integers(len(s) - n))
        out += s[start:start + n] * rng.uniform(0.5, 1.0) / np.sqrt(_power(s))
    return out


NOISES = {"white": white, "pink": pink, "babble": babble, "fan": fan}


def add_noise(pcm: np.ndarray, kind: str, snr_db: float, rng: np.random.Generator,
              sources: Sequence[np.ndarray] = ()) -> np.ndarray:
    """``pcm`` with ``kind`` noise at ``snr_db`` (the speech's power over the noise's, over
    the whole clip)."""
    x = np.asarray(pcm, dtype=np.float64)
    noise = NOISES[kind](len(x), rng, sources)
    noise *= np.sqrt(_power(x) / _power(noise) / 10 ** (snr_db / 10.0))
    return _to_int16(x + noise)


def room_response(rt60_s: float, rng: np.random.Generator) -> np.ndarray:
    """A room's impulse response: the direct path, then Gaussian noise decaying by 60 dB in
    ``rt60_s`` (Polack's statistical model), starting after a few milliseconds."""
    n = int(rt60_s * RATE_HZ)
    t = np.arange(n) / RATE_HZ
    tail = rng.standard_normal(n) * np.exp(-6.9 * t / rt60_s)
    tail[: int(0.004 * RATE_HZ)] = 0.0
    h = 0.35 * tail / np.sqrt(np.sum(tail ** 2))
    h[0] = 1.0
    return h


def reverb(pcm: np.ndarray, rt60_s: float, rng: np.random.Generator) -> np.ndarray:
    x = np.asarray(pcm, dtype=np.float64)
    h = room_response(rt60_s, rng)
    size = 1 << int(np.ceil(np.log2(len(x) + len(h))))
    y = np.fft.irfft(np.fft.rfft(x, size) * np.fft.rfft(h, size), size)[: len(x)]
    return _to_int16(y * np.sqrt(_power(x) / _power(y)))


def telephone(pcm: np.ndarray) -> np.ndarray:
    """A telephone line: 300-3400 Hz, sampled at 8 kHz and back up to 16 kHz."""
    x = np.asarray(pcm, dtype=np.float64)
    spectrum = np.fft.rfft(x)
    f = np.fft.rfftfreq(len(x), 1.0 / RATE_HZ)
    spectrum[(f < 300.0) | (f > 3400.0)] = 0.0
    narrow = np.fft.irfft(spectrum, len(x))[::2]  # 8 kHz
    up = np.interp(np.arange(len(x)) / 2.0, np.arange(len(narrow)), narrow)
    return _to_int16(up)


def clip(pcm: np.ndarray, clipped_fraction: float) -> np.ndarray:
    """Driven into its limits: the loudest ``clipped_fraction`` of samples cut flat, the
    rest amplified to full scale."""
    x = np.asarray(pcm, dtype=np.float64)
    level = float(np.quantile(np.abs(x), 1.0 - clipped_fraction)) or 1.0
    return _to_int16(np.clip(x, -level, level) * (FULL_SCALE / level))


def _to_int16(x: np.ndarray) -> np.ndarray:
    peak = float(np.max(np.abs(x))) if len(x) else 0.0
    if peak > FULL_SCALE:
        x = x * (FULL_SCALE / peak)
    return np.round(x).astype(np.int16)


#: The conditions the bench hears every held-out voice in.
CONDITIONS = ("clean", "white_20db", "pink_10db", "babble_10db", "fan_10db", "white_5db",
              "babble_5db", "reverb_0.6s", "reverb_0.6s_pink_10db", "telephone", "clipped")


def condition(pcm: np.ndarray, name: str, rng: np.random.Generator,
              sources: Sequence[np.ndarray] = ()) -> np.ndarray:
    """``pcm`` heard in the condition ``name`` (one of ``CONDITIONS``): ``clean``,
    ``telephone``, ``clipped``, ``<noise>_<snr>db``, ``reverb_<rt60>s`` optionally followed
    by a noise (the room's echo, then the noise in it)."""
    out = np.asarray(pcm, dtype=np.int16)
    if name == "clean":
        return out
    if name == "telephone":
        return telephone(out)
    if name == "clipped":
        return clip(out, 0.05)
    parts = name.split("_")
    if parts[0] == "reverb":
        out = reverb(out, float(parts[1].removesuffix("s")), rng)
        parts = parts[2:]
        if not parts:
            return out
    kind, snr = parts
    return add_noise(out, kind, float(snr.removesuffix("db")), rng, sources)
