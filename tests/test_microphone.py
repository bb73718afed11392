"""The microphone backend on a real audio path without a sound card: a private PulseAudio
daemon with a null sink whose monitor is the default source; espeak-ng's speech is played
into the sink with paplay while MicrophoneSpeechInput (sounddevice/PortAudio through ALSA's
pulse plugin) listens. Also ``handover hw check`` with and without an audio server."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import threading
import time

import pytest
import yaml

from app.console.session import Session
from hardware.audio import make_speech_input
from hardware.audio.inputs import MicrophoneSpeechInput
from hardware.interfaces import ConnectionFailed
from hardware.profile import PROFILES_DIR, load_profile
from language.parse import parse

SINK = "handover_test"
REQUEST = "could you bring me the red cup"
TABLE_WORDS = ["red", "cup", "green", "box", "blue", "ball"]
NO_SERVER = "unix:/nonexistent/handover-test/native"  # nothing answers there


@pytest.fixture(scope="module")
def pulse_server(tmp_path_factory):
    """A PulseAudio daemon of this module's own (socket, runtime dir, cookie in a tmp dir),
    reached through PULSE_SERVER; stopped, and the environment restored, at teardown."""
    exe = shutil.which("pulseaudio")
    if exe is None:
        pytest.skip("the pulseaudio binary is not installed (Debian: pulseaudio "
                    "pulseaudio-utils libasound2-plugins)")
    root = tmp_path_factory.mktemp("pulse")
    socket = root / "native"
    script = root / "default.pa"
    script.write_text(
        f"load-module module-native-protocol-unix socket={socket} auth-anonymous=1\n"
        f"load-module module-null-sink sink_name={SINK} rate=16000 channels=1\n"
        f"set-default-sink {SINK}\n"
        f"set-default-source {SINK}.monitor\n")
    env = {"HOME": str(root), "XDG_RUNTIME_DIR": str(root), "XDG_CONFIG_HOME": str(root),
           "PULSE_RUNTIME_PATH": str(root / "runtime"), "PULSE_STATE_PATH": str(root / "state"),
           "PULSE_COOKIE": str(root / "cookie")}
    log = (root / "pulseaudio.log").open("w")
    with pytest.MonkeyPatch.context() as mp:
        for key, value in env.items():
            mp.setenv(key, value)
        mp.setenv("PULSE_SERVER", f"unix:{socket}")
        # -n: no default script; as root the daemon warns but runs as this user's daemon
        proc = subprocess.Popen([exe, "--daemonize=no", "-n", "-F", str(script),
                                 "--exit-idle-time=-1", "--use-pid-file=no", "--realtime=no",
                                 "--disable-shm=yes", "--log-target=stderr"],
                                stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
        try:
            deadline = time.monotonic() + 15
            while subprocess.run(["pactl", "info"], capture_output=True, check=False,
                                 timeout=5).returncode != 0:
                if proc.poll() is not None or time.monotonic() > deadline:
                    log_text = (root / "pulseaudio.log").read_text()
                    pytest.fail(f"pulseaudio did not start: {log_text}")
                time.sleep(0.1)
            yield {"sink": SINK, "root": root}
        finally:
            proc.terminate()
            try:
                proc.wait(5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(5)
            log.close()


def _espeak(text: str, path) -> None:
    subprocess.run(["espeak-ng", "-v", "en-us", "-s", "160", "-w", str(path), text],
                   check=True, timeout=30, capture_output=True)


def _play(path) -> subprocess.CompletedProcess:
    return subprocess.run(["paplay", f"--device={SINK}", str(path)], capture_output=True,
                          text=True, timeout=30, check=False)


def _wait(mic, limit_s: float):
    end = time.monotonic() + limit_s
    while time.monotonic() < end:
        heard = mic.poll()
        if heard is not None:
            return heard
        time.sleep(0.02)
    raise AssertionError(f"no result within {limit_s} s")


@pytest.fixture
def mic(pulse_server):
    dev = make_speech_input({"backend": "microphone", "calibrate_s": 0.5})
    assert isinstance(dev, MicrophoneSpeechInput)
    dev.connect()
    yield dev
    dev.disconnect()


def test_microphone_hears_the_red_cup_request(mic, tmp_path):
    wav = tmp_path / "ask.wav"
    _espeak(REQUEST, wav)
    reading = mic.read()
    assert reading["sample_rate_hz"] == 16000 and reading["energy_threshold"] >= 0
    mic.set_vocabulary(TABLE_WORDS)
    mic.set_context("request")
    mic.listen(10.0)
    played = {}
    player = threading.Thread(target=lambda: played.update(r=_play(wav)))
    time.sleep(0.3)  # the capture is open: speech starts after some silence
    player.start()
    heard = _wait(mic, 30)
    player.join(30)
    assert played["r"].returncode == 0, played["r"].stderr
    assert heard.text == REQUEST and heard.source == "pocketsphinx"
    p = parse(heard.text, kinds=["cup", "box", "ball"])
    assert (p.intent, p.kind, p.color) == ("request", "cup", "red")


def test_silence_times_out_and_cancel_stops_the_capture(mic):
    t0 = time.monotonic()
    mic.listen(1.0)
    heard = _wait(mic, 10)
    assert heard.source == "timeout" and heard.text == ""
    assert time.monotonic() - t0 < 5
    mic.listen(30.0)
    time.sleep(0.3)
    worker = mic._worker
    mic.cancel()
    worker.thread.join(5)
    assert not worker.thread.is_alive()  # the capture ended at once, not after 30 s
    assert mic.poll() is None


def test_device_by_name_and_an_unknown_device(pulse_server):
    dev = make_speech_input({"backend": "microphone", "device_index": "pulse",
                             "calibrate_s": 0.2})
    dev.connect()
    assert "pulse" in dev.read()["device"]
    dev.disconnect()
    dev = make_speech_input({"backend": "microphone", "device_index": "no such mic"})
    with pytest.raises(ConnectionFailed, match="no input device 'no such mic'; inputs are"):
        dev.connect()
    assert not dev.is_connected


def test_console_opens_the_microphone(pulse_server, tmp_path, monkeypatch):
    session = Session(load_profile("sim"), record_dir=tmp_path)
    session._open_microphone({"backend": "microphone", "calibrate_s": 0.2})
    assert session.microphone is not None and session.microphone.is_connected
    assert session.microphone_error == ""
    session.microphone.disconnect()
    monkeypatch.setenv("PULSE_SERVER", NO_SERVER)
    session = Session(load_profile("sim"), record_dir=tmp_path)
    session._open_microphone({"backend": "microphone"})
    assert session.microphone is None
    assert "is an audio server (PulseAudio/PipeWire) running?" in session.microphone_error


# The stop spotter hears 90.3 % of held-out stops (bench dialogue, issue 14); these tests check
# that what it hears reaches the e-stop, so one miss of a single word gets one more try.
@pytest.mark.flaky(reruns=1)
def test_a_stop_said_into_the_console_s_microphone_presses_the_e_stop(pulse_server, tmp_path):
    """Push-to-talk's microphone is not the task's speech input (the console types for it),
    but between its listens its stop spotter presses the e-stop all the same."""
    session = Session(load_profile(_mic_profile(tmp_path)), record_dir=tmp_path)
    session.open()
    try:
        assert session.microphone is not None and not session.estop_latched
        stop = tmp_path / "stop.wav"
        _espeak("stop", stop)
        time.sleep(0.5)
        assert _play(stop).returncode == 0
        said_at = time.monotonic()
        while not session.estop_latched and time.monotonic() - said_at < 5:
            time.sleep(0.05)
        assert session.estop_latched, "the stop was not heard"
    finally:
        session.close()


def test_without_portaudio_connect_says_what_to_install():
    code = ("import ctypes.util\n"
            "ctypes.util.find_library = lambda name: None  # as if libportaudio2 were absent\n"
            "from hardware.audio import make_speech_input\n"
            "try:\n"
            "    make_speech_input({'backend': 'microphone'}).connect()\n"
            "except Exception as exc:\n"
            "    print(type(exc).__name__, exc)\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            timeout=60, check=False)
    assert result.stdout.startswith("ConnectionFailed speech_in.microphone: no PortAudio "
                                    "library: install Debian's libportaudio2"), result.stderr


# ---------------------------------------------------------------- hw check


def _mic_profile(directory) -> str:
    data = yaml.safe_load((PROFILES_DIR / "sim.yaml").read_text())
    data["name"] = "sim_microphone"
    data["devices"]["speech_in"] = {"backend": "microphone", "calibrate_s": 0.5}
    path = directory / "sim_microphone.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


def _hw_check(profile: str) -> tuple[subprocess.CompletedProcess, float]:
    t0 = time.monotonic()
    result = subprocess.run([sys.executable, "-m", "app", "hw", "check", "--profile", profile,
                             "--json"], capture_output=True, text=True, timeout=120,
                            check=False)
    return result, time.monotonic() - t0


def test_hw_check_reports_the_microphone(pulse_server, tmp_path):
    result, _ = _hw_check(_mic_profile(tmp_path))
    assert result.returncode == 0, result.stdout + result.stderr
    report = json.loads(result.stdout.strip().splitlines()[-1])
    speech_in = report["devices"]["speech_in"]
    assert report["ok"] and speech_in["ok"], speech_in
    assert speech_in["readings"]["sample_rate_hz"] == 16000
    assert "default" in speech_in["readings"]["device"]


def test_hw_check_without_an_audio_server_says_so(tmp_path, monkeypatch):
    monkeypatch.setenv("PULSE_SERVER", NO_SERVER)
    result, elapsed = _hw_check(_mic_profile(tmp_path))
    report = json.loads(result.stdout.strip().splitlines()[-1])
    speech_in = report["devices"]["speech_in"]
    if speech_in["ok"]:  # pragma: no cover - a machine with a sound card of its own
        pytest.skip("an ALSA input device answers here without an audio server")
    assert result.returncode == 1 and not report["ok"]
    assert "Traceback" not in result.stderr + result.stdout
    error = speech_in["error"]
    assert "\n" not in error
    assert error.startswith("speech_in.microphone: no audio input device: is an audio server "
                            "(PulseAudio/PipeWire) running?")
    assert speech_in["seconds"] < 3 and elapsed < 60
    assert all(d["ok"] for name, d in report["devices"].items() if name != "speech_in")


# The stop spotter hears 90.3 % of held-out stops (bench dialogue, issue 14); these tests check
# that what it hears reaches the e-stop, so one miss of a single word gets one more try.
@pytest.mark.flaky(reruns=1)
def test_a_stop_said_between_listens_is_spotted_on_the_open_microphone(mic, tmp_path):
    """Nobody listens (the robot is moving): "stop" played into the microphone is heard by
    the stop spotter within a second of the word's end (``paplay`` returns once the audio
    has drained), and a listen afterwards still hears its answer. How often other speech
    passes for a stop is ``bench dialogue``'s figure (rooms_false_stops), not this test's."""
    stops: list[tuple[float, object]] = []
    mic.on_stop(lambda heard: stops.append((time.monotonic(), heard)))
    other, stop = tmp_path / "other.wav", tmp_path / "stop.wav"
    _espeak("bring me the red cup", other)
    _espeak("stop", stop)
    time.sleep(0.5)
    assert _play(stop).returncode == 0
    said_at = time.monotonic()
    while not stops and time.monotonic() - said_at < 5:
        time.sleep(0.02)
    assert stops, "the stop was not heard"
    assert stops[0][0] - said_at < 1.0 and stops[0][1].source == "stop spotter"
    mic.set_vocabulary(TABLE_WORDS)
    mic.set_context("request")
    mic.listen(10.0)
    player = threading.Thread(target=lambda: (time.sleep(0.3), _play(other)))
    player.start()
    heard = _wait(mic, 30)
    player.join(30)
    assert heard.text == "bring me the red cup"
