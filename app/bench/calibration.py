"""The cascade's confidence model (``hardware/audio/cascade_confidence.json``): a logistic
regression from what the cascade saw (``engines.CONFIDENCE_FEATURES``) to whether it heard
the intent and slots right, so that its confidence is a probability.
``python -m app.bench.calibration [--clips N] [--out FILE]``.

The clips are the rooms bench's own kind (a command or a stop phrase, a voice, a rate, a pitch
and a room) but drawn from the *tuning* half of the voices with a seed of their own, so the
held-out figures of ``handover bench dialogue`` (its reliability table among them) stay
unseen. Every example weighs the same (a probability, not a detector). Same seed, same model.
"""

from __future__ import annotations

import json
import random
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from app.bench import rooms
from app.bench.logistic import fit_logistic, model_command

SEED = 99000
CLIPS = 800
L2 = 1.0


def examples(n: int = CLIPS, seed: int = SEED, progress=print) -> tuple[np.ndarray, np.ndarray]:
    """(features, heard right) of the cascade on ``n`` clips of the tuning voices."""
    from app.bench.acoustics import condition
    from app.bench.dialogue import OTHER_VOICES, VOICES, _meaning, _table, command_set
    from hardware.audio.engines import make_engine
    from hardware.audio.wavio import read_wav

    tuning, _ = rooms.split(rooms.voices(), tuned=VOICES + OTHER_VOICES)
    plan = rooms.clip_plan(command_set(), tuning, n, seed=seed)
    engine = make_engine("cascade", {"engine": "cascade", "table_only": True})
    engine.warm_up()
    rng = random.Random(0)
    x, y = [], []
    started = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="handover-calibration-") as tmp:
        babble = rooms.babble_voices(Path(tmp))
        for i, clip in enumerate(plan):
            path = Path(tmp) / "clip.wav"
            rooms.synthesize(clip["text"], path, clip["voice"], clip["rate"], clip["pitch"])
            pcm = condition(read_wav(path)[0], clip["condition"],
                            np.random.default_rng(clip["seed"]), babble)
            table = clip["table"] or _table(clip["text"], rng)
            for ctx in clip["contexts"]:
                engine.set_vocabulary([w for obj in table for w in obj])
                engine.set_context(ctx)
                heard, features = engine.decode(pcm)
                x.append(features)
                y.append(_meaning(clip["text"]) == _meaning(heard.text))
            if (i + 1) % 50 == 0 or i + 1 == n:
                progress(f"calibration: {i + 1}/{n} clips decoded "
                         f"({time.monotonic() - started:.0f} s)")
    return np.array(x), np.array(y, float)


def fit(x: np.ndarray, y: np.ndarray) -> dict:
    """The model on the raw features (weights per feature name, bias)."""
    from hardware.audio.engines import CONFIDENCE_FEATURES

    mean, scale, w, b = fit_logistic(x, y, L2, balanced=False)
    raw = w / scale
    return {"weights": {f: round(float(v), 6) for f, v in zip(CONFIDENCE_FEATURES, raw)},
            "bias": round(float(b - np.sum(raw * mean)), 6),
            "fitted_on": f"{len(y)} decodes of the tuning voices (python -m app.bench.calibration)",
            "right_share": round(float(y.mean()), 4)}


def main(argv: list[str] | None = None) -> int:
    from hardware.audio.engines import CONFIDENCE_MODEL

    def write(model: tuple, path: Path) -> None:
        path.write_text(json.dumps(fit(*model), indent=2) + "\n")

    return model_command("python -m app.bench.calibration", __doc__, "clips", CLIPS, 20, SEED,
                         CONFIDENCE_MODEL, examples, write, argv)


if __name__ == "__main__":
    sys.exit(main())
