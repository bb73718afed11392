"""``handover bench dialogue``'s voices and rooms (issue 14): the held-out split, and rooms that
do to the audio what they say."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from app.bench import acoustics, rooms
from app.bench.dialogue import OTHER_VOICES, VOICES, command_set

RATE = acoustics.RATE_HZ


def speech_like(seconds: float = 1.5, seed: int = 0) -> np.ndarray:
    """Voiced bursts: harmonics of 120-220 Hz, switched on and off like syllables."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * RATE)) / RATE
    f0 = rng.uniform(120, 220)
    voiced = sum(np.sin(2 * np.pi * f0 * k * t) / k for k in range(1, 12))
    envelope = (np.sin(2 * np.pi * 4 * t) > 0).astype(float)
    return (8000 * voiced * envelope / np.max(np.abs(voiced))).astype(np.int16)


def power(x) -> float:
    return float(np.mean(np.asarray(x, dtype=float) ** 2))


@pytest.mark.skipif(not shutil.which("espeak-ng"), reason="espeak-ng not installed")
def test_the_held_out_voices_share_none_with_the_tuning_half_and_stay_the_same():
    voices = rooms.voices()
    assert len(voices) > 500 and "en-us+f3" in voices and "en-gb+whisper" in voices
    tuning, held_out = rooms.split(voices, tuned=VOICES + OTHER_VOICES)
    assert not set(tuning) & set(held_out)
    assert set(tuning) | set(held_out) == set(voices)
    assert abs(len(tuning) - len(held_out)) <= 1
    assert set(VOICES + OTHER_VOICES) <= set(tuning)  # what earlier work listened to
    assert (tuning, held_out) == rooms.split(list(reversed(voices)), tuned=VOICES + OTHER_VOICES)


@pytest.mark.parametrize("kind", ["white", "pink", "fan", "babble"])
@pytest.mark.parametrize("snr_db", [20.0, 10.0, 5.0])
def test_noise_is_mixed_at_the_signal_to_noise_ratio_asked_for(kind, snr_db):
    clean = speech_like()
    others = [speech_like(0.8, seed) for seed in (1, 2, 3)]
    noisy = acoustics.add_noise(clean, kind, snr_db, np.random.default_rng(5), others)
    noise = noisy.astype(float) - clean
    assert 10 * np.log10(power(clean) / power(noise)) == pytest.approx(snr_db, abs=0.2)
    again = acoustics.add_noise(clean, kind, snr_db, np.random.default_rng(5), others)
    assert np.array_equal(noisy, again)  # the same seed, the same room


def test_pink_and_fan_noise_are_low_heavy_and_white_is_flat():
    rng = np.random.default_rng(0)

    def low_share(x):
        spectrum = np.abs(np.fft.rfft(x)) ** 2
        f = np.fft.rfftfreq(len(x), 1 / RATE)
        return spectrum[f < 1000].sum() / spectrum.sum()

    n = RATE * 2
    assert low_share(acoustics.white(n, rng)) == pytest.approx(1000 / 8000, abs=0.02)
    assert low_share(acoustics.pink(n, rng)) > 0.5
    assert low_share(acoustics.fan(n, rng)) > 0.8


def test_reverberation_keeps_the_loudness_and_rings_on_after_a_word():
    word = np.zeros(RATE, np.int16)
    word[:3200] = speech_like(0.2)
    wet = acoustics.reverb(word, 0.6, np.random.default_rng(1))
    assert power(wet) == pytest.approx(power(word), rel=0.01)
    after = slice(int(0.25 * RATE), int(0.45 * RATE))  # silence in the dry word
    assert power(word[after]) == 0 and power(wet[after]) > 1e-3 * power(word)


def test_a_telephone_line_keeps_300_to_3400_hz_only():
    t = np.arange(RATE) / RATE
    tones = {f: (3000 * np.sin(2 * np.pi * f * t)).astype(np.int16) for f in (100, 1000, 5000)}
    kept = {f: power(acoustics.telephone(x)) / power(x) for f, x in tones.items()}
    assert kept[1000] > 0.9 and kept[100] < 0.01 and kept[5000] < 0.01


def test_clipping_cuts_the_loudest_samples_flat_at_full_scale():
    clipped = acoustics.clip(speech_like(), 0.05)
    at_limit = np.mean(np.abs(clipped.astype(int)) >= 32766)
    assert 0.04 <= at_limit <= 0.08


def test_every_condition_is_heard_equally_often_and_the_plan_repeats_from_its_seed():
    voices = ["en-us+m3", "en-gb+f2", "en-029+klatt"]
    plan = rooms.clip_plan(command_set(), voices, 110)
    assert plan == rooms.clip_plan(command_set(), voices, 110)
    counts = {c: sum(p["condition"] == c for p in plan) for c in acoustics.CONDITIONS}
    assert set(counts.values()) == {10}
    stops = [p for p in plan if p["text"] in rooms.STOP_PHRASES]
    assert len(stops) >= 25 and {p["voice"] for p in plan} <= set(voices)
    assert all(rooms.RATES_WPM[0] <= p["rate"] <= rooms.RATES_WPM[1] for p in plan)
    for name in acoustics.CONDITIONS:  # every condition yields audio of the same length
        heard = acoustics.condition(speech_like(), name, np.random.default_rng(0),
                                    [speech_like(0.5, 9)])
        assert heard.dtype == np.int16 and len(heard) == len(speech_like())


def test_the_dialogue_bench_finds_the_checkout_s_utterance_files():
    """It looked under app/ since the benches moved there, and stopped with FileNotFoundError."""
    from app.bench.dialogue import DEV_FILES, EXTRA_FILE, parser_accuracy

    assert EXTRA_FILE.is_file() and any(p.is_file() for p in DEV_FILES)
    right, total = parser_accuracy(EXTRA_FILE)
    assert total > 50 and right / total >= 0.95
