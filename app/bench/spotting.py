"""The stop spotter's classifier (``hardware/audio/stop_model.npz``), made from speech we
synthesise: ``python -m app.bench.spotting [--windows N] [--seed S] [--out FILE]``.

Every window is ``spotter.WINDOW_S`` long and comes from the *tuning* half of the bench's
voices only (:func:`app.bench.rooms.split`), at rates and pitches across the bench's range,
in one of the bench's rooms (``acoustics.CONDITIONS``). Positives: a stop phrase, alone or
after the end of another sentence ("... the red cup. stop"). Negatives: commands, answers and
other speech, words that sound like stop ("top", "shop", "help", "hello"), and room noise
with nobody talking. The features are the spotter's own (whisper's encoder); the classifier
is an L2-regularised logistic regression fitted by Newton's method. Its threshold is the
highest that keeps ``RECALL`` of the stops in a five-fold cross-validation split by voice
(a voice's windows are all in one fold), so it is not set on windows it was fitted on.
Same seed, same model.
"""

from __future__ import annotations

import random
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from app.bench import acoustics, rooms
from app.bench.logistic import fit_logistic, model_command, predict

SEED = 1414
WINDOWS = 5000
L2 = 100.0
RECALL = 0.995
CONFUSABLE = ("top", "shop", "help", "hello", "stock", "hop", "step", "the top one", "drop it",
              "stay there", "sure", "not yet", "okay")
OTHER_SPEECH = ("what a nice day", "i will be there at five", "the meeting is on tuesday",
                "could you open the window", "where did i put my keys", "that looks good",
                "let me think about it", "it is on the left", "one two three four")


def phrases() -> tuple[list[str], list[str]]:
    """(stop phrases, other sentences): the bench's stop phrases and every stop command of
    its command set; its other commands and answers, and everyday speech."""
    from app.bench.dialogue import command_set
    from language.parse import parse

    commands = sorted({c[0] for c in command_set()})
    stops = sorted(set(rooms.STOP_PHRASES) | {c for c in commands if parse(c).intent == "stop"})
    return stops, [c for c in commands if c not in stops] + list(OTHER_SPEECH)


def _speech(text: str, voice: str, rng: random.Random, tmp: Path) -> np.ndarray:
    from hardware.audio.wavio import read_wav

    path = tmp / "w.wav"
    rooms.synthesize(text, path, voice, rng.randint(*rooms.RATES_WPM), rng.randint(*rooms.PITCH))
    return read_wav(path)[0]


def _heard_in(canvas: np.ndarray, speech_at: slice | None, name: str,
              rng: np.random.Generator, babble: list[np.ndarray]) -> np.ndarray:
    """The window in room ``name``: noise at the condition's SNR to the speech in it (or to a
    talker's usual level when nobody talks). Half the time only the speech is in the room and
    the rest is digital silence, as when a listen's short utterance is padded."""
    if speech_at is not None and rng.random() < 0.5:
        out = np.zeros_like(canvas)
        out[speech_at] = acoustics.condition(canvas[speech_at], name, rng, babble)
        return out
    if speech_at is None and name not in ("clean", "telephone", "clipped"):
        level = rng.uniform(1000.0, 4000.0)
        talker = (rng.standard_normal(len(canvas)) * level).astype(np.int16)
        noisy = acoustics.condition(talker, name, rng, babble).astype(np.float64) - talker
        return np.clip(noisy, -32768, 32767).astype(np.int16)
    return acoustics.condition(canvas, name, rng, babble)


def make_windows(voices: list[str], n: int, seed: int, progress=print):
    """``n`` labelled windows (pcm list, labels, voice of each)."""
    from hardware.audio.spotter import WINDOW_S
    from hardware.audio.engines import RATE_HZ

    stops, others = phrases()
    rng, nrng = random.Random(seed), np.random.default_rng(seed)
    size = int(WINDOW_S * RATE_HZ)
    out, labels, who = [], [], []
    started = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="handover-spotting-") as tmp_dir:
        tmp = Path(tmp_dir)
        babble = [_speech(t, rng.choice(voices), rng, tmp) for t in OTHER_SPEECH[:4]]
        for i in range(n):
            voice, kind = rng.choice(voices), rng.random()
            canvas = np.zeros(size, np.int16)
            speech_at = None
            if kind < 0.9:
                if kind < 0.4:
                    text, label = rng.choice(stops), 1
                elif kind < 0.8:
                    text, label = rng.choice(others), 0
                else:
                    text, label = rng.choice(CONFUSABLE), 0
                pcm = _speech(text, voice, rng, tmp)[:size]
                if label and rng.random() < 0.4:  # after the end of another sentence
                    before = _speech(rng.choice(others), voice, rng, tmp)
                    gap = np.zeros(int(rng.uniform(0.05, 0.4) * RATE_HZ), np.int16)
                    pcm = np.concatenate([before, gap, pcm])[-size:]
                start = rng.randint(0, size - len(pcm)) if label else \
                    rng.randint(min(0, size - len(pcm)), max(0, size - len(pcm)))
                if start < 0:  # a long sentence: a window somewhere inside it
                    pcm, start = pcm[-start:][:size], 0
                canvas[start:start + len(pcm)] = pcm
                speech_at = slice(start, start + len(pcm))
            else:
                label = 0
            name = acoustics.CONDITIONS[rng.randrange(len(acoustics.CONDITIONS))]
            out.append(_heard_in(canvas, speech_at, name, nrng, babble))
            labels.append(label)
            who.append(voice)
            if (i + 1) % 250 == 0 or i + 1 == n:
                progress(f"spotting: {i + 1}/{n} windows synthesised "
                         f"({time.monotonic() - started:.0f} s)")
    return out, np.array(labels, float), who


def train(n: int = WINDOWS, seed: int = SEED, progress=print) -> dict[str, np.ndarray]:
    from app.bench.dialogue import OTHER_VOICES, VOICES
    from hardware.audio.spotter import StopSpotter

    tuning, _ = rooms.split(rooms.voices(), tuned=VOICES + OTHER_VOICES)
    pcm, y, who = make_windows(tuning, n, seed, progress)
    spotter = StopSpotter(threshold=1.0)
    started = time.monotonic()
    x = []
    for i, window in enumerate(pcm):
        x.append(spotter.features(window))
        if (i + 1) % 500 == 0 or i + 1 == n:
            progress(f"spotting: {i + 1}/{n} windows encoded ({time.monotonic() - started:.0f} s)")
    x = np.array(x)
    bases = sorted({v.split("+")[0] for v in who})
    fold = np.array([bases.index(v.split("+")[0]) % 5 for v in who])
    held = np.zeros(len(y))
    for f in range(5):
        held[fold == f] = predict(fit_logistic(x[fold != f], y[fold != f], L2), x[fold == f])
    stop_scores = np.sort(held[y > 0])
    threshold = float(stop_scores[int(np.floor((1.0 - RECALL) * len(stop_scores)))])
    mean, scale, weights, bias = fit_logistic(x, y, L2)
    false = float(np.mean(held[y == 0] >= threshold))
    progress(f"spotting: threshold {threshold:.3f} (cross-validated recall "
             f"{np.mean(held[y > 0] >= threshold):.3f}, false stops {false:.3f})")
    return {"mean": mean.astype(np.float32), "scale": scale.astype(np.float32),
            "weights": weights.astype(np.float32), "bias": np.float32(bias),
            "threshold": np.float32(threshold), "seed": np.int64(seed),
            "windows": np.int64(n), "cv_false_rate": np.float32(false)}


def main(argv: list[str] | None = None) -> int:
    from hardware.audio.spotter import MODEL

    return model_command("python -m app.bench.spotting", __doc__, "windows", WINDOWS, 100, SEED,
                         MODEL, train, lambda model, path: np.savez(path, **model), argv)


if __name__ == "__main__":
    sys.exit(main())
