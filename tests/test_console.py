"""The operator console, driven with Textual's Pilot against a real sim session.

The sessions here run in lockstep (every tick advances sim time by one period) at up to 3x
real time, so a delivery takes seconds of wall time and the interface thread still gets its
share of the interpreter; one test runs the real-time pacing the console uses by default.

Screen snapshots are plain text (and SVG, for looking at) in tests/snapshots/; regenerate
them with ``UPDATE_SNAPSHOTS=1 pytest tests/test_console.py``.
"""

from __future__ import annotations

import difflib
import io
import os
import re
import shutil
import time
from pathlib import Path

import pytest
from conftest import lab_profile_on_loopback

from app.console.app import HandoverConsole
from app.console.driver import default_session_factory
from app.console.replay import load_recording
from app.console.screens.dialogs import ConfirmScreen, HelpScreen, PickScreen
from app.console.screens.replay import ReplayScreen
from app.console.session import Session
from app.console.widgets.panels import EventLog, Transcript
from app.console.widgets.tree_view import BehaviourTreeView
from app.runner import board
from hardware.interfaces import MotionStatus
from hardware.profile import load_profile

SNAPSHOTS = Path(__file__).parent / "snapshots"
RECORD = SNAPSHOTS / "replay_delivered.jsonl"
UPDATE = os.environ.get("UPDATE_SNAPSHOTS") == "1"
SMALL, LARGE = (80, 24), (160, 48)
WAIT_S = 180.0  # generous: other jobs share this machine's two cores


# ---------------------------------------------------------------- helpers


def make_app(tmp_path: Path, pacing: str = "lockstep", rate: float | None = 3.0,
             factory=None) -> HandoverConsole:
    records = tmp_path / "runs"
    factory = factory or default_session_factory(pacing=pacing, rate=rate, record_dir=records)
    return HandoverConsole(load_profile("sim"), None, factory, records_dir=records)


def offline_factory(profile, scenario) -> Session:
    """For screens that need no robot: the session cannot connect."""
    raise RuntimeError("no devices in this test")


async def wait_for(pilot, condition, timeout: float = WAIT_S, what: str = "") -> None:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if condition():
            return
        await pilot.pause(0.1)
    raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what or condition}")


def turns() -> list:
    return list(board().get("/dialogue/turns") or [])


def robot_asked(prefix: str) -> bool:
    return any(t.speaker == "robot" and (t.reply or "").startswith(prefix) for t in turns())


async def say(pilot, app: HandoverConsole, text: str) -> None:
    """The operator types ``text`` in the input line and presses Enter."""
    box = app.live.query_one("#say")
    box.focus()
    box.value = text
    await pilot.press("enter")


def statuses(app: HandoverConsole) -> dict[str, str]:
    snap = app.driver.session.runner.last
    return {b.name: b.status for b in snap.behaviours} if snap else {}


def screen_text(app) -> str:
    from rich.console import Console

    width, height = app.size
    console = Console(width=width, height=height, file=io.StringIO(), force_terminal=True,
                      color_system="truecolor", record=True, legacy_windows=False,
                      safe_box=False)
    console.print(app.screen._compositor.render_update(
        full=True, screen_stack=app._background_screens))
    return "\n".join(line.rstrip() for line in console.export_text().splitlines())


def check_snapshot(app, name: str) -> None:
    """The screen's text against tests/snapshots/<name>.txt (an SVG is kept beside it)."""
    text = screen_text(app)
    path = SNAPSHOTS / f"{name}.txt"
    if UPDATE or not path.exists():
        path.write_text(text + "\n")
        svg = re.sub(r"terminal-\d+", "terminal", app.export_screenshot(title=name))
        (SNAPSHOTS / f"{name}.svg").write_text(svg)
        if not UPDATE:
            pytest.fail(f"new snapshot {path.name} written: look at it, then run again")
        return
    expected = path.read_text().rstrip("\n")
    if text != expected:
        diff = "\n".join(difflib.unified_diff(expected.splitlines(), text.splitlines(),
                                              "expected", "now", lineterm=""))
        raise AssertionError(f"{path.name} differs (UPDATE_SNAPSHOTS=1 to accept):\n{diff}")


# ---------------------------------------------------------------- a delivery, by typing


async def test_typed_request_is_delivered(tmp_path):
    app = make_app(tmp_path)
    async with app.run_test(size=SMALL) as pilot:
        await wait_for(pilot, lambda: app.state == "ready", what="the sim to connect")
        await say(pilot, app, "bring me the red cup")
        await pilot.press("f3")
        await wait_for(pilot, lambda: app.state == "running", 30, "the run to start")
        # (the question is on the blackboard during the tick, the statuses after it)
        await wait_for(pilot, lambda: robot_asked("Shall I bring you the red cup")
                       and statuses(app).get("Confirm") == "RUNNING",
                       what="the confirmation question")
        assert statuses(app)["Execute grasp"] == "INVALID"  # no grasp before a yes
        await say(pilot, app, "yes")
        seen_handover = False

        def watch() -> bool:
            nonlocal seen_handover
            seen_handover |= statuses(app).get("Hand over") == "RUNNING"
            return app.state in ("finished", "stopped")

        await wait_for(pilot, watch, what="the outcome")
        await pilot.pause(0.5)
        session = app.driver.session
        assert app.state == "finished"
        assert session.outcome["outcome"] == "delivered", session.outcome
        assert session.outcome["object"] == {"kind": "cup", "color": "red"}
        assert seen_handover
        final = statuses(app)
        assert final["Hand over"] == "SUCCESS" and final["Pick and hand over"] == "SUCCESS"

        # what the operator saw: the tree, the transcript with confidence, the log
        tree = app.live.query_one(BehaviourTreeView)
        assert tree.root.label.plain.startswith("✔")
        heard = [t for t in app.live.query_one(Transcript).items
                 if getattr(t, "speaker", "") == "person"]
        assert [t.text for t in heard] == ["bring me the red cup", "yes"]
        assert all(t.confidence == 1.0 for t in heard) and heard[1].intent == "yes"
        log = [e.text for e in app.live.query_one(EventLog).items]
        assert any(line.startswith("ok   Hand over: released") for line in log)
        assert "outcome: delivered" in log
        assert "Hand over" in screen_text(app) or "Pick and hand over" in screen_text(app)
        record = session.record.path if session.record else None
    records = list((tmp_path / "runs").glob("*console*.jsonl"))
    assert records, "the console writes a run record"
    rec = load_recording(records[0] if record is None else record)
    assert rec.outcome and rec.outcome["outcome"] == "delivered"


# ---------------------------------------------------------------- emergency stop


async def reach_for_the_cup(pilot, app: HandoverConsole):
    """The red cup asked for and confirmed, the run started: back once the arm moves toward
    it. Returns the arm."""
    await wait_for(pilot, lambda: app.state == "ready", what="the sim to connect")
    await say(pilot, app, "bring me the red cup")
    await say(pilot, app, "yes")
    await pilot.press("f3")
    arm = app.driver.session.hal.arm
    await wait_for(pilot, lambda: statuses(app).get("Execute grasp") == "RUNNING"
                   and arm.ee_speed() > 0.03, what="the arm to move")
    return arm


async def test_estop_mid_motion_halts_the_arm(tmp_path):
    """Real-time pacing, as the console runs by default: F1 while the arm reaches for the cup
    halts it in that very call; the tree reports the stop; a confirmed reset clears it."""
    app = make_app(tmp_path, pacing="realtime", rate=1.5)
    async with app.run_test(size=SMALL) as pilot:
        arm = await reach_for_the_cup(pilot, app)

        # switching profile is refused while the arm moves
        app.switch_profile("sim")
        await wait_for(pilot, lambda: any("the arm is moving" in n.text for n in app.notices),
                       30, "the refusal")
        assert app.driver.session.profile.name == "sim"

        await pilot.press("f1")
        assert arm.motion_progress().status == MotionStatus.STOPPED  # in the key's handler
        assert app.driver.session.estop_latched
        await wait_for(pilot, lambda: app.state == "stopped", 30, "the stop to show")
        await wait_for(pilot, lambda: statuses(app).get("Pick and hand over") == "FAILURE",
                       30, "the tree to fail")
        snap = app.driver.session.runner.last
        guard = next(b for b in snap.behaviours if b.name == "Emergency stop clear")
        assert guard.status == "FAILURE" and "EMERGENCY STOP" in guard.feedback
        assert statuses(app)["Execute grasp"] == "INVALID"  # the task was stopped
        await pilot.pause(1.5)  # the world runs on while the arm settles
        assert arm.ee_speed() < 0.01
        assert arm.motion_progress().status == MotionStatus.STOPPED
        assert "STOPPED" in screen_text(app)

        # F3 does not restart a stopped robot; ctrl+r asks, and only a yes resets
        await pilot.press("f3")
        await pilot.pause(0.3)
        assert app.state == "stopped"
        await pilot.press("ctrl+r")
        await wait_for(pilot, lambda: isinstance(app.screen, ConfirmScreen), 10, "the question")
        await pilot.press("n")
        await pilot.pause(0.3)
        assert app.state == "stopped" and app.driver.session.estop_latched
        await pilot.press("ctrl+r")
        await wait_for(pilot, lambda: isinstance(app.screen, ConfirmScreen), 10, "the question")
        await pilot.press("y")
        await wait_for(pilot, lambda: app.state == "ready", 30, "the reset")
        assert not app.driver.session.estop_latched
        assert board().get("/safety/estop") == ""


async def test_stop_typed_while_the_arm_moves_stops_it_at_once(tmp_path):
    """Nobody listens while the arm reaches for the cup: "stop" typed then is not kept for
    the next question, the stop spotter hears it and the e-stop latches in that keypress."""
    app = make_app(tmp_path)
    async with app.run_test(size=SMALL) as pilot:
        arm = await reach_for_the_cup(pilot, app)
        await say(pilot, app, "stop")
        assert arm.motion_progress().status == MotionStatus.STOPPED  # in the Enter handler
        assert app.driver.session.estop_latched
        await wait_for(pilot, lambda: app.state == "stopped", 30, "the stop to show")
        assert board().get("/safety/estop") == 'the person said "stop"'
        assert "STOPPED" in screen_text(app)


async def test_estop_button_click_and_from_a_dialog(tmp_path):
    app = make_app(tmp_path)
    async with app.run_test(size=SMALL) as pilot:
        await wait_for(pilot, lambda: app.state == "ready", what="the sim to connect")
        await pilot.click("#estop")
        assert app.driver.session.estop_latched
        await wait_for(pilot, lambda: app.state == "stopped", 30, "the stop")
        await pilot.press("ctrl+r")
        await wait_for(pilot, lambda: isinstance(app.screen, ConfirmScreen), 10, "the question")
        await pilot.press("y")
        await wait_for(pilot, lambda: app.state == "ready", 30, "the reset")
        # from the help screen: F1 still stops, and its own button is there to click
        await pilot.press("f2")
        await wait_for(pilot, lambda: isinstance(app.screen, HelpScreen), 10, "help")
        await pilot.press("f1")
        assert app.driver.session.estop_latched
        assert app.screen.query("EStopButton")


# ---------------------------------------------------------------- switching profile


async def test_switch_to_an_unreachable_profile_keeps_the_console(tmp_path):
    app = make_app(tmp_path)
    async with app.run_test(size=SMALL) as pilot:
        await wait_for(pilot, lambda: app.state == "ready", what="the sim to connect")
        first = app.driver.session
        await pilot.press("f7")
        await wait_for(pilot, lambda: isinstance(app.screen, PickScreen), 10, "the list")
        options = app.screen.query_one("#pick-list")
        ids = [options.get_option_at_index(i).id for i in range(options.option_count)]
        assert {"sim", "lab_franka_netft"} <= set(ids)
        template = options.get_option_at_index(ids.index("lab_franka_netft"))
        assert template.disabled and "template: " in str(template.prompt)  # not connectable
        await pilot.press("escape")
        # the lab profile filled in with loopback addresses where nothing listens
        app.switch_profile(lab_profile_on_loopback(tmp_path))
        await wait_for(pilot, lambda: any("could not switch to lab_franka_netft" in n.text
                                          for n in app.notices), 30, what="the failure")
        failure = next(n for n in app.notices if n.text.startswith("profile lab_franka_netft:"))
        assert failure.severity == "error"
        assert re.search(r"\b(arm|gripper|ft_sensor|speech_in)\b", failure.text), failure.text
        await wait_for(pilot, lambda: app.state == "ready" and app.driver.session is not None,
                       what="the sim to come back")
        assert app.driver.session is not first and app.driver.session.profile.name == "sim"
        assert app.info.profile == "sim"
        # still usable: a tick runs
        await pilot.press("f4")
        await wait_for(pilot, lambda: app.driver.session.runner.ticks == 1, 30, "one tick")
        assert app.state == "paused"


# ---------------------------------------------------------------- devices that fail or listen


async def test_a_failing_device_is_a_message_not_a_crash(tmp_path):
    app = make_app(tmp_path)
    async with app.run_test(size=SMALL) as pilot:
        await wait_for(pilot, lambda: app.state == "ready", what="the sim to connect")
        await pilot.press("f3")
        await wait_for(pilot, lambda: app.driver.session.runner.ticks > 5, 30, "ticks")
        world = app.driver.session.hal.world
        world.inject_fault("arm", "error")
        await wait_for(pilot, lambda: app.state == "stopped", 60, "the fault to stop the run")
        errors = [n.text for n in app.notices if n.severity == "error"]
        assert any("arm" in e for e in errors), errors  # told, in a toast
        def logged() -> list[str]:
            return [e.text for e in app.live.query_one(EventLog).items if e.severity == "error"]

        await wait_for(pilot, lambda: any("arm" in e for e in logged()), 10, "the log")
        assert "STOPPED" in screen_text(app)
        await pilot.press("ctrl+t")  # the robot panel says which device does not answer
        await wait_for(pilot, lambda: "arm: arm: error" in screen_text(app), 10, "the panel")
        world.clear_faults()
        await pilot.press("ctrl+r")
        await wait_for(pilot, lambda: isinstance(app.screen, ConfirmScreen), 10, "the question")
        await pilot.press("y")
        await wait_for(pilot, lambda: app.state == "ready", 30, "the reset")
        await pilot.press("f4")
        await wait_for(pilot, lambda: app.driver.session.runner.ticks == 1, 30, "a tick")


class FakeMicrophone:
    """Push-to-talk hears one sentence, with the recogniser's own confidence."""

    name = "speech_in.microphone"

    def __init__(self) -> None:
        self.listening = False

    def listen(self, timeout_s: float) -> None:
        self.listening = True

    def poll(self):
        from hardware.interfaces import Heard

        return Heard("bring me the red cup", 0.62, 0.4, "fake") if self.listening else None

    def cancel(self) -> None:
        self.listening = False

    def disconnect(self) -> None:
        pass


async def test_push_to_talk_feeds_what_the_microphone_heard(tmp_path):
    app = make_app(tmp_path)
    async with app.run_test(size=SMALL) as pilot:
        await wait_for(pilot, lambda: app.state == "ready", what="the sim to connect")
        assert app.check_action("push_to_talk", ()) is False  # no microphone in sim
        session = app.driver.session
        session.microphone = FakeMicrophone()
        app.info.microphone = True
        app.refresh_bindings()
        await pilot.press("f9")
        await wait_for(pilot, lambda: any("heard on the microphone" in n.text
                                          for n in app.notices), 30, "the microphone")
        assert session.speech_in.pending() == 1
        await pilot.press("f3")
        # heard with confidence 0.62: checked before anything else (issue 14)
        await wait_for(pilot, lambda: robot_asked("Did you say the red cup?"),
                       what="the checking question")
        def heard():  # the transcript panel catches up at its next frame
            return [t for t in app.live.query_one(Transcript).items
                    if getattr(t, "speaker", "") == "person"]

        await wait_for(pilot, heard, 10, "the person's turn in the transcript")
        assert heard()[0].confidence == pytest.approx(0.62)


# ---------------------------------------------------------------- replay


async def test_replay_a_record_tick_by_tick(tmp_path):
    runs = tmp_path / "runs"
    runs.mkdir()
    shutil.copy(RECORD, runs / RECORD.name)
    rec = load_recording(RECORD)
    app = make_app(tmp_path, factory=offline_factory)
    async with app.run_test(size=SMALL) as pilot:
        await wait_for(pilot, lambda: app.state == "offline", 30, "the offline console")
        await pilot.press("f8")
        await wait_for(pilot, lambda: isinstance(app.screen, PickScreen), 10, "the list")
        await pilot.press("enter")
        await wait_for(pilot, lambda: isinstance(app.screen, ReplayScreen)
                       and app.screen.rec is not None, 30, "the record")
        screen = app.screen
        tree = screen.query_one(BehaviourTreeView)

        def shown(name: str) -> str:
            return next(b.status for b in tree._bt_rows if b.name == name)

        assert screen.index == 0 and shown("Pick and hand over") == "RUNNING"
        await pilot.press("right", "right")
        assert screen.index == 2
        assert [shown(b.name) for b in rec.trees[2]] == [b.status for b in rec.trees[2]]
        await pilot.press("n")  # the next event
        assert screen.index in rec.event_ticks() and screen.index > 2
        await pilot.press("end")
        assert screen.index == len(rec) - 1
        assert shown("Hand over") == "SUCCESS"
        log = [e.text for e in screen.query_one(EventLog).items]
        assert "outcome: delivered" in log
        spoken = [t.text for t in screen.query_one(Transcript).items
                  if getattr(t, "speaker", "") == "person"]
        assert spoken == ["could you bring me the red cup", "yes"]
        await pilot.press("home")
        assert screen.index == 0
        assert not [t for t in screen.query_one(Transcript).items
                    if getattr(t, "speaker", "") == "person"]
        await pilot.press("f1")  # the stop works here too (no arm: it says so)
        await pilot.press("escape")
        assert app.screen is app.live


# ---------------------------------------------------------------- snapshots


async def test_snapshot_live_screen(tmp_path):
    app = make_app(tmp_path)
    async with app.run_test(size=SMALL) as pilot:
        await wait_for(pilot, lambda: app.state == "ready" and app.frames > 0,
                       what="the sim to connect")
        await pilot.pause(0.5)
        check_snapshot(app, "live_80x24")
        await pilot.press("ctrl+t")  # the robot panel
        await pilot.pause(0.3)
        check_snapshot(app, "live_robot_80x24")
        await pilot.resize_terminal(*LARGE)
        await pilot.pause(0.8)
        check_snapshot(app, "live_160x48")


async def test_snapshot_help_and_replay(tmp_path):
    app = make_app(tmp_path, factory=offline_factory)
    async with app.run_test(size=SMALL) as pilot:
        await wait_for(pilot, lambda: app.state == "offline", 30, "the offline console")
        await pilot.press("f2")
        await pilot.pause(0.3)
        check_snapshot(app, "help_80x24")
        await pilot.press("escape")
        app.open_replay(str(RECORD))
        await wait_for(pilot, lambda: isinstance(app.screen, ReplayScreen)
                       and app.screen.rec is not None, 30, "the record")
        rec = app.screen.rec
        app.screen.seek(rec.index_at(15.0))  # carrying to the person
        await pilot.pause(0.3)
        check_snapshot(app, "replay_80x24")
        await pilot.resize_terminal(*LARGE)
        await pilot.pause(0.5)
        check_snapshot(app, "replay_160x48")


# ---------------------------------------------------------------- the command


def test_console_command_bad_profile_is_one_line(capsys):
    from app.cli import main

    assert main(["console", "--profile", "no_such_profile"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown profile" in err[0]
    assert main(["console", "--scenario", "no/such/file.yaml"]) == 2
