"""The stop spotter on audio: a continuous stream with other speech around the stop, and its
model (made by ``python -m app.bench.spotting``, reproducible from its seed)."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from app.bench.acoustics import add_noise
from hardware.audio.spotter import StopSpotter, windows
from hardware.audio.wavio import read_wav
from hardware.interfaces import ConnectionFailed

pytestmark = pytest.mark.skipif(shutil.which("espeak-ng") is None, reason="needs espeak-ng")
RATE = 16000


def spoken(text: str, tmp_path, voice: str = "en-us", rate: int = 160) -> np.ndarray:
    from hardware.audio.outputs import synthesize_wav

    path = tmp_path / "said.wav"
    synthesize_wav(text, path, voice=voice, rate_wpm=rate)
    return read_wav(path)[0]


def stream_of(parts: list[np.ndarray], gap_s: float = 0.4) -> tuple[np.ndarray, list[float]]:
    """The parts one after another with a pause between, and where each starts (s)."""
    gap = np.zeros(int(gap_s * RATE), np.int16)
    out, starts = [], []
    at = 0
    for p in parts:
        starts.append(at / RATE)
        out += [p, gap]
        at += len(p) + len(gap)
    return np.concatenate(out), starts


def stops_in(spotter: StopSpotter, audio: np.ndarray, chunk_s: float = 0.1) -> list[float]:
    stream = spotter.stream()
    n = int(chunk_s * RATE)
    for i in range(0, len(audio), n):
        stream.feed(audio[i:i + n])
    return stream.heard_at


def test_a_stop_in_a_long_stream_of_other_speech_is_raised_within_half_a_second(tmp_path):
    """(False stops in streams of speech happen: ``handover bench dialogue`` counts them.)"""
    before = [spoken(t, tmp_path) for t in ("could you bring me the red cup please",
                                            "i think the blue ball is nicer")]
    stop = spoken("stop", tmp_path)
    after = [spoken(t, tmp_path) for t in ("and then the green box", "thank you very much")]
    audio, starts = stream_of(before + [stop] + after)
    audio = add_noise(audio, "pink", 20.0, np.random.default_rng(3))
    stop_ends = starts[2] + len(stop) / RATE
    heard = stops_in(StopSpotter(), audio)
    assert any(starts[2] < t <= stop_ends + 0.5 for t in heard), (heard, starts[2], stop_ends)


def test_a_room_with_nobody_talking_raises_no_stop():
    from app.bench.rooms import noise_only

    for room in ("fan_10db", "pink_10db", "white_20db"):
        audio = noise_only(room, 10.0, np.random.default_rng(5), ())
        assert stops_in(StopSpotter(), audio) == [], room


def test_a_listen_s_utterance_is_searched_window_by_window(tmp_path):
    spotter = StopSpotter()
    long = np.concatenate([spoken("bring me the red cup no wait", tmp_path),
                           spoken("stop it now", tmp_path)])
    assert len(windows(long)) >= 2
    assert spotter.in_audio(long) is not None
    assert spotter.in_audio(spoken("bring me the red cup please", tmp_path)) is None
    assert spotter.in_audio(np.zeros(800, np.int16)) is None  # shorter than a window


def test_a_broken_model_file_is_one_clear_message(tmp_path):
    bad = tmp_path / "stop_model.npz"
    bad.write_bytes(b"not a model")
    with pytest.raises(ConnectionFailed, match="stop spotter: cannot read its model"):
        StopSpotter(bad).in_audio(np.zeros(RATE, np.int16))


def test_the_spotter_model_is_made_again_the_same_from_its_seed(monkeypatch):
    from app.bench import spotting

    monkeypatch.setattr(spotting, "RECALL", 0.9)
    a = spotting.train(20, seed=7, progress=lambda line: None)
    b = spotting.train(20, seed=7, progress=lambda line: None)
    assert a.keys() == b.keys()
    for k in a:
        assert np.array_equal(a[k], b[k]), k
    assert a["weights"].shape == (3 * 384,) and 0.0 < float(a["threshold"]) < 1.0


@pytest.mark.parametrize("module, args, says", [
    ("spotting", ["--windows", "5"], "--windows must be at least 100, not 5"),
    ("spotting", ["--out", "/nonexistent/stop_model.npz"], "--out: no folder /nonexistent"),
    ("calibration", ["--clips", "0"], "--clips must be at least 20, not 0"),
])
def test_the_model_commands_refuse_bad_arguments_before_the_work(module, args, says):
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-m", f"app.bench.{module}", *args],
                          capture_output=True, text=True, timeout=60, check=False)
    assert done.returncode == 2
    assert says in done.stderr and "Traceback" not in done.stderr
