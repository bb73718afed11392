"""Every acceptance scenario of ../shared/scenarios ends with the outcome it expects, and
``handover run`` keeps the CLI contract: JSON keys, exit statuses, run records."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest
from conftest import SHARED, franka_sim_profile

from app.record import read_record
from app.scenario import load_scenario
from app.scripted import run_scenario
from hardware.profile import load_profile

SCENARIOS = sorted((SHARED / "scenarios").glob("*.yaml"))
SUMMARY_KEYS = {"scenario", "seed", "outcome", "expected", "passed", "object", "sim_time_s",
                "wall_time_s", "ticks", "grasp_attempts", "release_latency_ms",
                "max_contact_force_n", "min_human_distance_m", "record"}


def handover(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "app", *args], capture_output=True, text=True,
                          timeout=600, cwd=cwd)


@pytest.mark.parametrize("profile", ["sim", "franka_sim"])
@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_acceptance_scenario_outcome(path, profile, tmp_path):
    """The same tree on both arm backends: only the profile changes (franka_sim on a loopback
    address of its own, so that runs never meet on libfranka's fixed ports)."""
    scenario = load_scenario(path)
    if profile == "franka_sim":
        profile = franka_sim_profile(tmp_path)
    summary = run_scenario(scenario, load_profile(profile), record_dir=tmp_path)
    assert summary["outcome"] == scenario.expect_outcome, summary.get("reason")
    assert summary["passed"]
    if scenario.expect_object:
        assert summary["object"] == scenario.expect_object
    if summary["outcome"] == "delivered":
        assert summary["release_latency_ms"] < 100
    assert SUMMARY_KEYS <= set(summary)
    lines = list(read_record(summary["record"]))
    assert lines[0]["type"] == "header"
    assert sum(line["type"] == "tick" for line in lines) == summary["ticks"]
    assert lines[-1]["event"] == "outcome" and lines[-1]["outcome"] == summary["outcome"]
    kinds = {line.get("event") for line in lines}
    assert "dialogue" in kinds and "safety" in kinds
    # each tick says where the arm was and what each force sensor read on it
    arms = [line["arm"] for line in lines if line["type"] == "tick"]
    assert all(len(a["tcp_m"]) == 3 and len(a["q_rad"]) == 7 for a in arms)
    felt = max(max(a["wrist_force_n"], a["external_force_n"]) for a in arms)
    assert felt == pytest.approx(summary["max_contact_force_n"], abs=0.011)


def test_same_seed_same_run(tmp_path):
    scenario = load_scenario(SHARED / "scenarios" / "declined.yaml")
    a = run_scenario(scenario, load_profile("sim"), record_dir=tmp_path / "a")
    b = run_scenario(scenario, load_profile("sim"), record_dir=tmp_path / "b")
    keep = ("outcome", "sim_time_s", "ticks", "max_contact_force_n", "min_human_distance_m")
    assert {k: a[k] for k in keep} == {k: b[k] for k in keep}


def test_run_json_prints_the_summary_last_and_exits_0(tmp_path):
    result = handover("run", "--profile", "sim", "--scenario",
                      str(SHARED / "scenarios" / "not_found.yaml"), "--json",
                      "--record-dir", str(tmp_path))
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout.strip().splitlines()[-1])
    assert SUMMARY_KEYS <= set(summary) and summary["outcome"] == "not_found"
    assert summary["record"].startswith(str(tmp_path))


def test_run_a_directory_prints_one_line_each_then_the_totals(tmp_path):
    for name in ("not_found.yaml", "declined.yaml"):
        shutil.copy(SHARED / "scenarios" / name, tmp_path / name)
    result = handover("run", "--scenario", str(tmp_path), "--json", "--record-dir",
                      str(tmp_path / "runs"))
    lines = [json.loads(line) for line in result.stdout.strip().splitlines()]
    assert result.returncode == 0
    assert [line["outcome"] for line in lines[:2]] == ["declined", "not_found"]
    assert lines[-1] == {"runs": 2, "passed": 2, "failed": 0}


def test_an_unexpected_outcome_exits_1(tmp_path):
    text = (SHARED / "scenarios" / "not_found.yaml").read_text().replace(
        "outcome: not_found", "outcome: delivered")
    (tmp_path / "wrong.yaml").write_text(text)
    result = handover("run", "--scenario", str(tmp_path / "wrong.yaml"), "--json",
                      "--record-dir", str(tmp_path))
    assert result.returncode == 1
    assert json.loads(result.stdout.strip().splitlines()[-1])["passed"] is False


@pytest.mark.parametrize("args, words", [
    (["--scenario", "nowhere.yaml"], "no such file"),
    (["--scenario", "{bad}"], "no such file"),
    (["--profile", "moon", "--scenario", "x.yaml"], "unknown profile"),
    (["--seed", "abc", "--scenario", "x.yaml"], "invalid int value"),
])
def test_bad_run_input_exits_2(args, words, tmp_path):
    result = handover("run", *args, cwd=tmp_path)
    assert result.returncode == 2 and words in result.stderr
    assert "Traceback" not in result.stderr
