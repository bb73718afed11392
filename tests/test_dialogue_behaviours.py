"""Tick tests of the dialogue behaviours (py_trees tests style: tick, then assert status and
feedback). Speech devices are the real text-queue input and console output, on a manual clock."""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace

import py_trees
import pytest
from py_trees.common import Access, Status

from behaviors.dialogue.behaviours import (
    OUTCOME_KEY,
    STOP_KEY,
    TARGET_KEY,
    TURNS_KEY,
    Clarify,
    Confirm,
    Listen,
    Say,
    Target,
    Turn,
    Understand,
)
from hardware.audio.inputs import TextSpeechInput
from hardware.audio.outputs import ConsoleSpeechOutput
from hardware.interfaces import Heard
from trees.dialogue import create_dialogue_subtree


@dataclass(frozen=True)
class Obj:
    kind: str | None
    color: str | None


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


@pytest.fixture(autouse=True)
def clean_blackboard():
    py_trees.blackboard.Blackboard.clear()
    yield
    py_trees.blackboard.Blackboard.clear()


def board(objects: list, target: Target | None = None) -> py_trees.blackboard.Client:
    bb = py_trees.blackboard.Client(name="test")
    for key in ("/perception/objects", TARGET_KEY):
        bb.register_key(key=key, access=Access.WRITE)
    for key in (OUTCOME_KEY, STOP_KEY, TURNS_KEY, "/dialogue/resolution"):
        bb.register_key(key=key, access=Access.READ)
    bb.set("/perception/objects", objects)
    if target is not None:
        bb.set(TARGET_KEY, target)
    return bb


def rig(entries: list, speech_clock: bool = False):
    clock = Clock()
    speech_in = TextSpeechInput(entries, clock=clock)
    speech_out = ConsoleSpeechOutput(stream=False, clock=clock if speech_clock else None)
    speech_in.connect()
    speech_out.connect()
    return SimpleNamespace(speech_in=speech_in, speech_out=speech_out), clock


def setup(root: py_trees.behaviour.Behaviour, hal, clock) -> None:
    py_trees.trees.setup(root, hal=hal, clock=clock)


RED_CUP = Target(0, "cup", "red", Obj("cup", "red"))


def test_confirm_yes() -> None:
    bb = board([Obj("cup", "red")], RED_CUP)
    hal, clock = rig(["yes"])
    confirm = Confirm(timeout_s=1.0)
    setup(confirm, hal, clock)
    confirm.tick_once()
    assert confirm.status == Status.RUNNING
    assert confirm.feedback_message.startswith("listening")
    assert hal.speech_out.spoken == ["Shall I bring you the red cup?"]
    confirm.tick_once()
    assert confirm.status == Status.SUCCESS
    assert confirm.feedback_message == "confirmed: red cup"
    assert bb.get(OUTCOME_KEY) is None
    turns = bb.get(TURNS_KEY)
    assert [t.speaker for t in turns] == ["robot", "person"]
    assert isinstance(turns[1], Turn) and turns[1].parse.intent == "yes"
    assert turns[1].confidence == 1.0


@pytest.mark.parametrize("answer", ["no", "no thanks", "cancel", "never mind"])
def test_confirm_no_or_cancel_declines(answer) -> None:
    bb = board([Obj("cup", "red")], RED_CUP)
    hal, clock = rig([answer])
    confirm = Confirm(timeout_s=1.0)
    setup(confirm, hal, clock)
    confirm.tick_once()
    assert confirm.status == Status.RUNNING
    confirm.tick_once()
    assert confirm.status == Status.FAILURE
    assert confirm.feedback_message.startswith("declined")
    assert bb.get(OUTCOME_KEY) == "declined"
    assert hal.speech_out.spoken[-1] == "Okay, I won't bring it."


def test_confirm_silence_reasks_once_then_counts_as_no() -> None:
    bb = board([Obj("cup", "red")], RED_CUP)
    hal, clock = rig([])
    confirm = Confirm(timeout_s=2.0)
    setup(confirm, hal, clock)
    confirm.tick_once()
    assert (confirm.status, confirm.feedback_message) == (Status.RUNNING,
                                                          "listening (timeout 2 s)")
    clock.t = 1.0
    confirm.tick_once()
    assert confirm.status == Status.RUNNING  # still within the timeout
    clock.t = 2.5
    confirm.tick_once()
    assert confirm.status == Status.RUNNING
    assert confirm.feedback_message == (
        "saying: Sorry, I didn't hear you. Shall I bring you the red cup?")
    confirm.tick_once()
    assert confirm.feedback_message.startswith("listening")
    clock.t = 5.0
    confirm.tick_once()
    assert confirm.status == Status.FAILURE
    assert confirm.feedback_message == "no answer: taken as no"
    assert bb.get(OUTCOME_KEY) == "declined"
    silent = [t for t in bb.get(TURNS_KEY) if t.speaker == "person"]
    assert [t.heard for t in silent] == ["", ""]


def test_confirm_reask_count_is_configurable() -> None:
    board([Obj("cup", "red")], RED_CUP)
    hal, clock = rig([])
    confirm = Confirm(timeout_s=1.0, reasks=0)
    setup(confirm, hal, clock)
    confirm.tick_once()
    clock.t = 1.5
    confirm.tick_once()
    assert confirm.status == Status.FAILURE


def test_confirm_unclear_answer_asks_again_then_yes() -> None:
    board([Obj("cup", "red")], RED_CUP)
    hal, clock = rig(["the weather is nice today", "yes"])
    confirm = Confirm(timeout_s=1.0)
    setup(confirm, hal, clock)
    confirm.tick_once()
    confirm.tick_once()
    assert confirm.status == Status.RUNNING
    assert hal.speech_out.spoken[-1] == "Please answer yes or no. Shall I bring you the red cup?"
    confirm.tick_once()
    confirm.tick_once()
    assert confirm.status == Status.SUCCESS


def test_confirm_correction_changes_target_and_still_needs_yes() -> None:
    bb = board([Obj("cup", "red"), Obj("cup", "blue")], RED_CUP)
    hal, clock = rig(["no, the blue one", "yes"])
    confirm = Confirm(timeout_s=1.0)
    setup(confirm, hal, clock)
    confirm.tick_once()
    confirm.tick_once()
    assert confirm.status == Status.RUNNING
    assert hal.speech_out.spoken[-1] == "Shall I bring you the blue cup?"
    assert bb.get(TARGET_KEY).index == 1
    confirm.tick_once()
    confirm.tick_once()
    assert confirm.status == Status.SUCCESS
    assert confirm.feedback_message == "confirmed: blue cup"


def test_stop_mid_dialogue_raises_the_safety_flag() -> None:
    bb = board([Obj("cup", "red")], RED_CUP)
    hal, clock = rig(["stop"])
    confirm = Confirm(timeout_s=1.0)
    setup(confirm, hal, clock)
    confirm.tick_once()
    assert bb.get(STOP_KEY) is False
    confirm.tick_once()
    assert confirm.status == Status.FAILURE
    assert confirm.feedback_message == "stop requested"
    assert bb.get(STOP_KEY) is True
    assert bb.get(OUTCOME_KEY) is None  # the safety layer decides the outcome (aborted)


def test_listen_stop_sets_flag() -> None:
    bb = board([Obj("cup", "red")])
    hal, clock = rig(["please stop"])
    listen = Listen(timeout_s=1.0)
    setup(listen, hal, clock)
    listen.tick_once()
    assert listen.status == Status.FAILURE
    assert bb.get(STOP_KEY) is True


def test_listen_reprompts_then_hears() -> None:
    hal, clock = rig([{"silent": True}, "bring me the red cup"])
    board([Obj("cup", "red")])
    listen = Listen(prompt="What would you like?", timeout_s=1.0, reprompts=1)
    setup(listen, hal, clock)
    listen.tick_once()
    assert listen.feedback_message == "listening (timeout 1 s)"
    clock.t = 1.2
    listen.tick_once()
    assert listen.status == Status.RUNNING
    assert listen.feedback_message.startswith("saying: Sorry, I didn't hear you.")
    listen.tick_once()
    listen.tick_once()
    assert listen.status == Status.SUCCESS
    assert listen.feedback_message == "heard 'bring me the red cup' (request)"


def test_listen_terminate_invalid_cancels() -> None:
    hal, clock = rig([])
    board([])
    listen = Listen(timeout_s=5.0)
    setup(listen, hal, clock)
    listen.tick_once()
    assert listen.status == Status.RUNNING
    listen.stop(Status.INVALID)
    assert listen.feedback_message == "cancelled"
    assert hal.speech_in.poll() is None  # nothing pending after cancel


def tick_until_done(root, clock, dt: float = 0.1, limit: int = 500) -> int:
    for i in range(limit):
        root.tick_once()
        clock.t += dt
        if root.status != Status.RUNNING:
            return i + 1
    raise AssertionError(f"still running: {root.feedback_message}")


def test_clarification_dialogue_two_cups() -> None:
    bb = board([Obj("cup", "red"), Obj("cup", "blue")])
    hal, clock = rig(["bring me the cup", "the blue one", "yes"], speech_clock=True)
    tree = create_dialogue_subtree(timeout_s=5.0)
    setup(tree, hal, clock)
    tree.tick_once()
    assert tree.status == Status.RUNNING
    assert tree.children[0].feedback_message == (
        "saying: What would you like me to bring you?")
    tick_until_done(tree, clock)
    assert tree.status == Status.SUCCESS
    assert bb.get(TARGET_KEY).color == "blue"
    assert "Which cup, the red one or the blue one?" in hal.speech_out.spoken
    assert hal.speech_out.spoken[-1] == "Shall I bring you the blue cup?"
    assert clock.t > 3 * 0.4  # each sentence took sim time


def test_clarify_cancel_declines() -> None:
    bb = board([Obj("cup", "red"), Obj("cup", "blue")])
    hal, clock = rig(["give me a cup", "cancel"])
    tree = create_dialogue_subtree(timeout_s=5.0)
    setup(tree, hal, clock)
    tick_until_done(tree, clock)
    assert tree.status == Status.FAILURE
    assert bb.get(OUTCOME_KEY) == "declined"
    assert tree.children[2].feedback_message == "person said cancel"


def test_not_found_says_what_is_on_the_table() -> None:
    bb = board([Obj("ball", "red"), Obj("box", "green")])
    hal, clock = rig(["please give me the orange can"])
    tree = create_dialogue_subtree(timeout_s=5.0)
    setup(tree, hal, clock)
    tick_until_done(tree, clock)
    assert tree.status == Status.FAILURE
    assert bb.get(OUTCOME_KEY) == "not_found"
    assert hal.speech_out.spoken[-1] == (
        "I can't see an orange can. I can see a red ball and a green box.")


def test_understand_replies_to_greeting_then_takes_request() -> None:
    bb = board([Obj("cup", "red")])
    hal, clock = rig(["hello", "i'd love the red mug", "sure"])
    tree = create_dialogue_subtree(timeout_s=5.0)
    setup(tree, hal, clock)
    tick_until_done(tree, clock)
    assert tree.status == Status.SUCCESS
    assert hal.speech_out.spoken[1].startswith("Hello!")
    assert bb.get(TARGET_KEY).index == 0
    kinds = [(t.speaker, t.parse.intent if t.parse else None) for t in bb.get(TURNS_KEY)]
    assert ("person", "greet") in kinds and ("person", "yes") in kinds


def test_clarify_without_ambiguity_passes_through() -> None:
    board([Obj("cup", "red")], RED_CUP)
    hal, clock = rig([])
    clarify = Clarify()
    setup(clarify, hal, clock)
    clarify.tick_once()
    assert clarify.status == Status.SUCCESS
    assert clarify.feedback_message == "nothing to clarify: red cup"


def test_say_waits_for_sim_time_and_can_be_interrupted() -> None:
    board([])
    hal, clock = rig([], speech_clock=True)
    say = Say(text="Here is your cup.")
    setup(say, hal, clock)
    say.tick_once()
    assert (say.status, say.feedback_message) == (Status.RUNNING, "saying: Here is your cup.")
    clock.t = 10.0
    say.tick_once()
    assert (say.status, say.feedback_message) == (Status.SUCCESS, "said: Here is your cup.")
    say2 = Say(text="A long sentence that is cut off.")
    setup(say2, hal, clock)
    say2.tick_once()
    say2.stop(Status.INVALID)
    assert hal.speech_out.progress().interrupted


def test_setup_without_hal_fails_clearly() -> None:
    with pytest.raises(RuntimeError, match="hal"):
        Listen().setup()


def test_understand_without_anything_heard_fails() -> None:
    board([])
    hal, clock = rig([])
    understand = Understand()
    setup(understand, hal, clock)
    understand.tick_once()
    assert understand.status == Status.FAILURE
    assert understand.feedback_message == "nothing heard yet"


class _ContextRecordingInput(TextSpeechInput):
    """The text input, noting the context each listen was primed with."""

    def __init__(self, entries, clock) -> None:
        super().__init__(entries, clock=clock)
        self.contexts: list[str | None] = []

    def set_context(self, expecting) -> None:
        super().set_context(expecting)
        self.contexts.append(expecting)


def test_each_stage_tells_the_recogniser_what_it_asked() -> None:
    board([Obj("cup", "red"), Obj("cup", "blue")])
    clock = Clock()
    speech_in = _ContextRecordingInput(["hello", "bring me the cup", "the blue one", "yes"],
                                       clock)
    speech_out = ConsoleSpeechOutput(stream=False)
    speech_in.connect()
    speech_out.connect()
    tree = create_dialogue_subtree(timeout_s=5.0)
    setup(tree, SimpleNamespace(speech_in=speech_in, speech_out=speech_out), clock)
    tick_until_done(tree, clock)
    assert tree.status == Status.SUCCESS
    # Listen, Understand (after the greeting), Clarify, Confirm
    assert speech_in.contexts == ["request", "request", "clarify", "answer"]


def test_a_speech_input_without_set_context_still_works() -> None:
    class Old:  # a speech input written before contexts existed
        def __init__(self, inner) -> None:
            self.inner = inner

        def __getattr__(self, name):
            if name == "set_context":
                raise AttributeError(name)
            return getattr(self.inner, name)

    board([Obj("cup", "red")], RED_CUP)
    hal, clock = rig(["yes"])
    hal = SimpleNamespace(speech_in=Old(hal.speech_in), speech_out=hal.speech_out)
    confirm = Confirm(timeout_s=1.0)
    setup(confirm, hal, clock)
    confirm.tick_once()
    confirm.tick_once()
    assert confirm.status == Status.SUCCESS


def doubtful(text: str, confidence: float = 0.3) -> Heard:
    """What a recogniser heard without being sure of it."""
    return Heard(text, confidence, 0.2, "cascade:doubtful")


def test_a_request_heard_with_low_confidence_is_checked_before_it_is_acted_on() -> None:
    bb = board([Obj("ball", "green"), Obj("ball", "blue")])
    hal, clock = rig([doubtful("bring me the green ball"), "yes", "yes"])
    tree = create_dialogue_subtree(timeout_s=5.0)
    setup(tree, hal, clock)
    tick_until_done(tree, clock)
    assert tree.status == Status.SUCCESS
    assert hal.speech_out.spoken[1:] == ["Did you say the green ball?",
                                         "Shall I bring you the green ball?"]
    assert bb.get(TARGET_KEY).color == "green"


def test_a_check_answered_no_asks_for_the_request_again_and_a_sure_one_is_not_checked() -> None:
    bb = board([Obj("ball", "green"), Obj("ball", "blue")])
    hal, clock = rig([doubtful("bring me the green ball"), "no",
                      Heard("the blue ball please", 0.9, 0.2, "cascade"), "yes"])
    tree = create_dialogue_subtree(timeout_s=5.0)
    setup(tree, hal, clock)
    tick_until_done(tree, clock)
    assert tree.status == Status.SUCCESS
    assert hal.speech_out.spoken[1:] == ["Did you say the green ball?",
                                         "Sorry. What would you like me to bring?",
                                         "Shall I bring you the blue ball?"]
    assert bb.get(TARGET_KEY).color == "blue"


def test_a_correction_in_answer_to_the_check_replaces_the_request() -> None:
    board([Obj("ball", "green"), Obj("cup", "blue")])
    hal, clock = rig([doubtful("bring me the green ball"), "no the blue cup", "yes"])
    tree = create_dialogue_subtree(timeout_s=5.0)
    setup(tree, hal, clock)
    tick_until_done(tree, clock)
    assert tree.status == Status.SUCCESS
    assert hal.speech_out.spoken[-1] == "Shall I bring you the blue cup?"


def test_checks_that_are_never_confirmed_end_the_task_after_max_turns() -> None:
    bb = board([Obj("ball", "green")])
    hal, clock = rig([doubtful("bring me the green ball"), "no"] * 4)
    tree = create_dialogue_subtree(timeout_s=5.0)
    setup(tree, hal, clock)
    tick_until_done(tree, clock)
    assert tree.status == Status.FAILURE
    assert bb.get(OUTCOME_KEY) == "failed"
    assert hal.speech_out.spoken.count("Did you say the green ball?") <= 3
