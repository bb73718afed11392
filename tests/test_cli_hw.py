"""``handover hw check``, the CLI's help and its handling of bad flags."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from app.commands.hw import check_devices
from hardware.hal import build_hal
from hardware.profile import load_profile


def handover(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "app", *args], capture_output=True, text=True,
                          timeout=120)


def test_hw_check_sim_reads_every_device():
    result = handover("hw", "check", "--profile", "sim", "--json")
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout.strip().splitlines()[-1])
    assert report["ok"] and report["profile"] == "sim"
    devices = report["devices"]
    assert {"arm", "gripper", "ft_sensor", "camera", "human"} <= set(devices)
    assert all(d["ok"] for d in devices.values())
    assert len(devices["arm"]["readings"]["joint_positions_rad"]) == 7
    assert devices["camera"]["readings"]["width"] == 640
    assert 0.5 < devices["camera"]["readings"]["depth_min_m"] < 1.5  # the table, in metres
    assert devices["human"]["readings"]["body_position_m"][:2] == [0.35, 0.75]


def test_a_device_that_stops_answering_is_named_with_the_reason():
    hal = build_hal(load_profile("sim"))
    hal.world.inject_fault("ft_sensor", "silent")
    report = check_devices(hal)
    hal.disconnect()
    assert not report["ft_sensor"]["ok"] and "no answer" in report["ft_sensor"]["error"]
    assert report["arm"]["ok"] and report["camera"]["ok"]
    assert not any(d.is_connected for d in hal.devices().values())  # nothing left running


def test_unknown_flag_and_subcommand_exit_2_without_traceback():
    for args in (["hw", "check", "--bogus"], ["teleport"], ["bench", "nonsense"]):
        result = handover(*args)
        assert result.returncode == 2, args
        assert "Traceback" not in result.stderr and result.stderr.count("\n") == 1


@pytest.mark.parametrize("args, line", [
    (["--bogus"], "handover: unrecognized arguments: --bogus"),
    ([], "handover: a command is required (see 'handover --help')"),
    (["run", "--scenario", "x.yaml", "--bogus"], "handover run: unrecognized arguments: --bogus"),
    (["run"], "handover run: the following arguments are required: --scenario"),
    (["hw", "check", "--bogus"], "handover hw check: unrecognized arguments: --bogus"),
    (["hw"], "handover hw: a command is required (see 'handover hw --help')"),
])
def test_a_usage_error_names_the_command_once(args, line):
    result = handover(*args)
    assert result.returncode == 2 and result.stderr == line + "\n"


def test_help_tells_a_user_what_it_is_and_how_to_start():
    out = handover("--help").stdout
    assert out.startswith("usage: handover [-h] COMMAND ...\n\n"
                          "Hand a person the object they ask for: a behaviour-tree robot\n"
                          "on MuJoCo simulation or real hardware.\n")
    assert ("examples:\n"
            "  handover run --profile sim --scenario scenarios/delivered_red_cup.yaml\n"
            "  handover console --profile sim\n") in out
    assert "``" not in out and "app/commands" not in out  # no developer docstring


def test_help_is_available_for_each_command():
    for args in (["--help"], ["hw", "check", "--help"], ["bench", "--help"],
                 ["profiles", "--help"]):
        result = handover(*args)
        assert result.returncode == 0 and "usage" in result.stdout


@pytest.mark.parametrize("bench, variable, value, says", [
    ("putback", "HANDOVER_BENCH_PUTBACK_RUNS", "lots",
     "HANDOVER_BENCH_PUTBACK_RUNS must be a whole number"),
    ("putback", "HANDOVER_BENCH_PUTBACK_BATCHES", "sim:loud",
     "HANDOVER_BENCH_PUTBACK_BATCHES lists batches from sim:quiet, sim:hog, franka_sim:quiet"),
    ("people", "HANDOVER_BENCH_PEOPLE_RUNS", "0", "HANDOVER_BENCH_PEOPLE_RUNS must be a whole"),
    ("dialogue", "HANDOVER_BENCH_DIALOGUE_HALF", "both",
     "HANDOVER_BENCH_DIALOGUE_HALF='both': held_out or tuning"),
    ("people", "HANDOVER_BENCH_PEOPLE_MODES", "ssm,fast",
     "HANDOVER_BENCH_PEOPLE_MODES='ssm,fast': modes are ssm_pfl, ssm_only, zones"),
])
def test_a_nonsense_bench_setting_is_one_message_and_exit_2(bench, variable, value, says):
    import os

    result = subprocess.run([sys.executable, "-m", "app", "bench", bench],
                            capture_output=True, text=True, timeout=120,
                            env=dict(os.environ, **{variable: value}))
    assert result.returncode == 2, result.stderr
    assert says in result.stderr and "Traceback" not in result.stderr
    assert result.stderr.count("\n") == 1 and result.stdout == ""


def test_bench_json_is_one_object_a_line_with_progress_on_stderr(monkeypatch, capsys):
    """cli.md's contract: ``bench --json`` prints one JSON object per benchmark on stdout; the
    progress lines long benches print go to stderr."""
    import argparse
    import types

    from app.bench import Result
    from app.commands import bench

    def run():
        print("noisy 1/2 ...", flush=True)
        result = Result("noisy")
        result.figures["x"] = 1
        return result

    monkeypatch.setitem(sys.modules, "tests_noisy_bench", types.SimpleNamespace(run=run))
    monkeypatch.setitem(bench.BENCHES, "noisy", "tests_noisy_bench")
    assert bench.run(argparse.Namespace(names=["noisy"], json=True)) == 0
    out, err = capsys.readouterr()
    assert [json.loads(line)["figures"] for line in out.splitlines()] == [{"x": 1}]
    assert "noisy 1/2 ..." in err
