"""The behaviours a tree file may use, by the ID its XML names them with (BehaviorTree.CPP v4
style: ``<MoveArm name="Lift" target="above_grasp" dz="0.1"/>``).

Each entry names the class and its ports: the parameters an XML attribute sets (typed, with
the constructor's default) and the blackboard keys it reads and writes. Keys fixed by the
behaviour are ports with a default a file cannot change; a parameter of type ``key`` is a key
the behaviour takes as an argument (written ``{/perception/objects}``, BT.CPP's blackboard
pointer syntax). ``trees/`` loads and checks trees against this registry and writes its
``<TreeNodesModel>`` from it, so Groot2 can edit the files.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import py_trees

from behaviors.dialogue.behaviours import (
    DEFAULT_TIMEOUT_S,
    Clarify,
    Confirm,
    Listen,
    Say,
    Understand,
)
from behaviors.dialogue.texts import COMPOSERS
from behaviors.grasp.behaviour import PlanGrasp
from behaviors.grasp.execute import (
    CheckGrip,
    CheckPlan,
    CheckWeight,
    CloseGripper,
    GiveUp,
    GripperStopped,
    KeepGrip,
    NextGrasp,
    NoteFailure,
    NothingToPutDown,
    OpenForGrasp,
    SettleAndTare,
    Weigh,
)
from behaviors.handover.behaviour import (
    ComputeHandoverPose,
    HandOver,
    OpenGripper,
    PersonMoved,
    TakenHold,
)
from behaviors.motion import TARGETS, MoveArm
from behaviors.perception.behaviour import Perceive
from behaviors.safety.behaviour import (
    ContactForceLimit,
    EmergencyStop,
    MakeWay,
    SpeedAndSeparation,
)
from behaviors.task import CommitTarget, HoldingSomething, RelocateTarget


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


REQUIRED = _Required()  # the default of a parameter a file must set
TYPES = {"double": "double", "int": "int", "bool": "bool", "string": "std::string"}  # BT.CPP's


class PortError(ValueError):
    """A port value that is not of its port's type."""


@dataclass(frozen=True)
class Param:
    """An input port set by an XML attribute and passed to the constructor as ``arg``."""

    name: str
    type: str  # double | int | bool | string | key
    default: Any = None  # REQUIRED, None (optional, no value) or a value of the type
    doc: str = ""
    choices: tuple[str, ...] = ()
    arg: str = ""  # the constructor's keyword, when it is not ``name``
    value_type: str = ""  # for a key: the type of the value stored there

    @property
    def keyword(self) -> str:
        return self.arg or self.name

    def parse(self, text: str) -> Any:
        """The typed value of an attribute's text; PortError naming what is allowed."""
        text = text.strip()
        if self.type == "double":
            try:
                value = float(text)
            except ValueError:
                raise PortError(f"expected a number, got {text!r}") from None
            if not math.isfinite(value):
                raise PortError(f"expected a finite number, got {text!r}")
            return value
        if self.type == "int":
            try:
                return int(text)
            except ValueError:
                raise PortError(f"expected an integer, got {text!r}") from None
        if self.type == "bool":
            if text.lower() not in ("true", "false"):
                raise PortError(f"expected true or false, got {text!r}")
            return text.lower() == "true"
        if self.type == "key":
            return parse_key(text)
        if self.choices and text not in self.choices:
            raise PortError(f"expected one of {', '.join(self.choices)}, got {text!r}")
        return text

    def format(self, value: Any) -> str:
        """The attribute text of a value (``parse(format(v)) == v``)."""
        if self.type == "bool":
            return "true" if value else "false"
        if self.type == "key":
            return f"{{{value}}}"
        if self.type == "double":
            text = repr(float(value))
            return text.removesuffix(".0")
        return str(value)


def parse_key(text: str) -> str:
    """``{/a/b}`` → ``/a/b``: an absolute blackboard key in BT.CPP's pointer syntax."""
    if not (text.startswith("{/") and text.endswith("}")) or len(text) < 4:
        raise PortError(f"expected a blackboard key like {{/task/target}}, got {text!r}")
    return text[1:-1]


@dataclass(frozen=True)
class Key:
    """A blackboard key the behaviour always uses: a port whose value a file cannot change."""

    name: str
    key: str
    access: str  # in | out | inout
    value_type: str
    doc: str = ""


@dataclass(frozen=True)
class NodeSpec:
    id: str
    cls: type
    kind: str  # Action | Condition (BT.CPP's node types for leaves)
    doc: str
    params: tuple[Param, ...] = ()
    keys: tuple[Key, ...] = ()
    extra_reads: Callable[[dict[str, Any]], Iterable[str]] | None = None  # by parameter values
    extra_writes: Callable[[dict[str, Any]], Iterable[str]] | None = None  # by parameter values

    def param(self, name: str) -> Param | None:
        return next((p for p in self.params if p.name == name), None)

    def key(self, name: str) -> Key | None:
        return next((k for k in self.keys if k.name == name), None)

    def values(self, given: dict[str, Any]) -> dict[str, Any]:
        """Every parameter's value: the given ones, the defaults for the rest."""
        return {p.name: given.get(p.name, p.default) for p in self.params}

    def reads(self, given: dict[str, Any]) -> list[str]:
        values = self.values(given)
        keys = [k.key for k in self.keys if k.access in ("in", "inout")]
        keys += [v for p in self.params if p.type == "key" and (v := values[p.name])]
        if self.extra_reads is not None:
            keys += [key for key in self.extra_reads(values) if key]
        return list(dict.fromkeys(keys))

    def writes(self, given: dict[str, Any] | None = None) -> list[str]:
        keys = [k.key for k in self.keys if k.access in ("out", "inout")]
        if self.extra_writes is not None:
            keys += [key for key in self.extra_writes(self.values(given or {})) if key]
        return list(dict.fromkeys(keys))

    def build(self, name: str, given: dict[str, Any]) -> py_trees.behaviour.Behaviour:
        """The behaviour; ValueError (from the constructor) when the values do not go
        together."""
        return self.cls(name=name, **{self.param(k).keyword: v for k, v in given.items()})


# ---------------------------------------------------------------- the entries

OBJECTS = Param("objects", "key", "/perception/objects", "the objects on the table",
                arg="objects_key", value_type="list[DetectedObject]")
TIMEOUT = Param("timeout_s", "double", DEFAULT_TIMEOUT_S, "seconds to wait for an answer")
REPROMPTS = Param("reprompts", "int", 1, "times to ask again after silence")


def dialogue_keys(reads: tuple[str, ...] = ()) -> tuple[Key, ...]:
    """The keys every dialogue behaviour may write (the turn log, the last utterance, the
    target, the outcome), ``reads`` among them read too."""
    keys = (("stop_requested", "/safety/stop_requested", "bool", "a spoken stop"),
            ("turns", "/dialogue/turns", "list[Turn]", "every turn, for the run record"),
            ("heard", "/dialogue/heard", "Heard", "the last utterance"),
            ("parse", "/dialogue/parse", "Parse", "what the last utterance means"),
            ("context", "/dialogue/context", "DialogueContext", "what was said before"),
            ("resolution", "/dialogue/resolution", "Resolution", "which object was meant"),
            ("target", "/dialogue/target", "Target", "the object agreed on"),
            ("outcome", "/task/outcome", "str", "declined, not_found or failed"))
    return tuple(Key(name, key, "inout" if name in reads else "out", kind, doc)
                 for name, key, kind, doc in keys)


SAFETY_STATUS = Key("status", "/safety/status", "inout", "SafetyStatus",
                    "what the guard found, for the console")
PLAN = Key("plan", "/grasp/plan", "in", "GraspPlan")
ATTEMPTS = Key("attempts", "/grasp/attempts", "out", "list[GraspAttempt]",
               "every attempt, for the run record")
EXECUTION_DOC = "the attempt under way and what its steps measured"
EXECUTION = Key("execution", "/grasp/execution", "inout", "GraspExecution", EXECUTION_DOC)
EXECUTION_IN = Key("execution", "/grasp/execution", "in", "GraspExecution", EXECUTION_DOC)
EXECUTION_OUT = Key("execution", "/grasp/execution", "out", "GraspExecution", EXECUTION_DOC)
CANDIDATE = Key("candidate", "/grasp/candidate", "in", "Grasp", "the grasp being tried")
CANDIDATE_OUT = Key("candidate", "/grasp/candidate", "out", "Grasp", "the grasp being tried")
STAGE_DOC = "the attempt's stage, and why it failed"
STAGE_IN = Key("stage", "/grasp/stage", "in", "StageReport", STAGE_DOC)
STAGE_OUT = Key("stage", "/grasp/stage", "out", "StageReport", STAGE_DOC)

SPECS = (
    NodeSpec("EmergencyStop", EmergencyStop, "Condition",
             "FAILURE while the emergency stop is pressed (console, scenario, a spoken stop)",
             keys=(Key("estop", "/safety/estop", "inout", "str", "why it was pressed"),
                   Key("stop_requested", "/safety/stop_requested", "in", "bool",
                       "a spoken stop"),
                   SAFETY_STATUS)),
    NodeSpec("ContactForceLimit", ContactForceLimit, "Condition",
             "FAILURE (arm stopped) once the contact force exceeds the profile's limit",
             keys=(SAFETY_STATUS,)),
    NodeSpec("SpeedAndSeparation", SpeedAndSeparation, "Condition",
             "caps the TCP speed by ISO/TS 15066's separation from the person to every link; "
             "always SUCCESS", keys=(SAFETY_STATUS,)),
    NodeSpec("MakeWay", MakeWay, "Condition",
             "asks the person to step back while they hold the arm's motion; FAILURE (task "
             "failed, said why) once held for give_up_after_s",
             params=(Param("ask_after_s", "double", 3.0, "seconds held before asking"),
                     Param("ask_every_s", "double", 8.0, "seconds between asks"),
                     Param("give_up_after_s", "double", 30.0, "seconds held in all before "
                           "giving up")),
             keys=(SAFETY_STATUS,)),
    NodeSpec("Perceive", Perceive, "Action",
             "takes a frame from the table camera and finds the objects on the table",
             params=(Param("timeout_s", "double", 5.0, "seconds to wait for the pipeline"),
                     Param("capture_in_worker", "bool", False,
                           "capture in the worker thread (cameras usable from any thread)")),
             keys=(Key("objects", "/perception/objects", "out", "list[DetectedObject]"),
                   Key("stamp", "/perception/stamp", "out", "float", "the frame's stamp, s"))),
    NodeSpec("Listen", Listen, "Action",
             "listens for one utterance (after saying prompt); re-prompts on silence",
             params=(Param("prompt", "string", None, "what to say first"), TIMEOUT, REPROMPTS,
                     Param("reprompt", "string",
                           "Sorry, I didn't hear you. What would you like me to bring?",
                           "what to say after silence"),
                     Param("silence_outcome", "string", "declined",
                           "the task's outcome when nothing is said"),
                     OBJECTS),
             keys=dialogue_keys()),
    NodeSpec("Understand", Understand, "Action",
             "turns the last utterance into a target; replies to anything else",
             params=(Param("max_turns", "int", 3, "replies and checks before giving up"),
                     TIMEOUT, REPROMPTS,
                     Param("check_below", "double", 0.9,
                           "a request heard with less confidence is checked: did you say ...?"),
                     OBJECTS),
             keys=dialogue_keys(reads=("parse", "heard"))),
    NodeSpec("Clarify", Clarify, "Action",
             "asks which one until the answer picks one object",
             params=(Param("max_attempts", "int", 2, "questions before giving up"), TIMEOUT,
                     REPROMPTS, OBJECTS),
             keys=dialogue_keys(reads=("resolution", "target"))),
    NodeSpec("Confirm", Confirm, "Action",
             "asks for consent: SUCCESS only on a yes",
             params=(Param("reasks", "int", 1, "times to ask again after silence"),
                     Param("max_unclear", "int", 2, "unclear answers before taking it as no"),
                     TIMEOUT, OBJECTS),
             keys=dialogue_keys(reads=("target",))),
    NodeSpec("Say", Say, "Action",
             "says text, the string at text_key, or what the composer compose makes",
             params=(Param("text", "string", None, "a sentence"),
                     Param("text_key", "key", None, "a blackboard key holding the sentence",
                           value_type="str"),
                     Param("compose", "string", None,
                           "; ".join(f"{k}: {c.doc}" for k, c in COMPOSERS.items()),
                           choices=tuple(COMPOSERS)),
                     Param("wait", "bool", True, "wait until it is said"), OBJECTS),
             keys=dialogue_keys(),
             extra_reads=lambda v: COMPOSERS[v["compose"]].reads if v["compose"] else ()),
    NodeSpec("CommitTarget", CommitTarget, "Action",
             "the confirmed object becomes the task's target",
             keys=(Key("confirmed", "/dialogue/target", "in", "Target", "the object agreed on"),
                   Key("target", "/task/target", "out", "DetectedObject"))),
    NodeSpec("PlanGrasp", PlanGrasp, "Action",
             "plans grasps of the target among the other objects",
             params=(Param("planner", "string", "antipodal", "the planner",
                           choices=("antipodal", "naive")),
                     Param("table_z", "double", 0.0, "the table top's height, m")),
             keys=(Key("target", "/task/target", "in", "DetectedObject"),
                   Key("objects", "/perception/objects", "in", "list[DetectedObject]"),
                   Key("plan", "/grasp/plan", "out", "GraspPlan"))),
    NodeSpec("CheckPlan", CheckPlan, "Action",
             "starts executing the grasp plan: SUCCESS when it has grasps",
             keys=(PLAN, Key("target", "/task/target", "in", "DetectedObject"), ATTEMPTS,
                   Key("needs_reperceive", "/grasp/needs_reperceive", "out", "bool",
                       "cleared: no fresh look asked for yet"),
                   Key("active", "/grasp/active", "out", "Grasp", "cleared: nothing held"),
                   EXECUTION_OUT, CANDIDATE_OUT, STAGE_OUT)),
    NodeSpec("NextGrasp", NextGrasp, "Action",
             "takes the plan's next grasp and opens the hand to its opening; FAILURE when the "
             "plan has no more (or a device failed)",
             keys=(PLAN, EXECUTION, CANDIDATE_OUT, STAGE_OUT, ATTEMPTS)),
    NodeSpec("GripperStopped", GripperStopped, "Action",
             "waits until the fingers stop moving", keys=(STAGE_OUT,)),
    NodeSpec("SettleAndTare", SettleAndTare, "Action",
             "lets the arm settle, then tares the wrist F/T sensor",
             params=(Param("settle_s", "double", 0.5, "seconds to settle"),), keys=(STAGE_OUT,)),
    NodeSpec("CloseGripper", CloseGripper, "Action",
             "closes the hand on the grasp being tried; SUCCESS once the fingers stop",
             params=(Param("force_n", "double", 40.0,
                           "grasp force, N, for a grasp that sets none"),),
             keys=(CANDIDATE, EXECUTION, STAGE_OUT)),
    NodeSpec("CheckGrip", CheckGrip, "Condition",
             "SUCCESS when the closed fingers grip something (neither nothing nor air)",
             keys=(CANDIDATE, EXECUTION_IN, STAGE_OUT)),
    NodeSpec("KeepGrip", KeepGrip, "Action",
             "RUNNING while the fingers hold something, FAILURE once it slipped out",
             keys=(STAGE_OUT,)),
    NodeSpec("Weigh", Weigh, "Action",
             "weighs the load with the wrist F/T sensor",
             params=(Param("settle_s", "double", 0.3, "seconds for the load to settle"),
                     Param("weigh_s", "double", 0.3, "seconds of samples to average")),
             keys=(EXECUTION, STAGE_OUT)),
    NodeSpec("CheckWeight", CheckWeight, "Condition",
             "SUCCESS when the load weighs what the target may and the grip holds: the grasp "
             "becomes the active one",
             keys=(CANDIDATE, EXECUTION, STAGE_OUT, ATTEMPTS,
                   Key("active", "/grasp/active", "out", "Grasp", "the grasp that holds it"))),
    NodeSpec("NoteFailure", NoteFailure, "Action",
             "records the failed attempt and stops the arm; FAILURE when a device failed",
             keys=(Key("stage", "/grasp/stage", "in", "StageReport",
                       "the stage that failed, and why"), CANDIDATE, EXECUTION, ATTEMPTS)),
    NodeSpec("NothingToPutDown", NothingToPutDown, "Condition",
             "SUCCESS unless the hand still carries the object after a failed lift",
             keys=(STAGE_IN, EXECUTION_IN)),
    NodeSpec("OpenForGrasp", OpenForGrasp, "Action",
             "opens the hand to the opening of the grasp being tried",
             params=(Param("max_wait_s", "double", 2.0, "seconds to wait at most"),),
             keys=(CANDIDATE,)),
    NodeSpec("GiveUp", GiveUp, "Action",
             "FAILURE after the attempts, asking for a fresh look (unless a device failed)",
             keys=(EXECUTION_IN,
                   Key("needs_reperceive", "/grasp/needs_reperceive", "out", "bool",
                       "the plan's grasps failed: look again"))),
    NodeSpec("RelocateTarget", RelocateTarget, "Action",
             "after a fresh look, the target is the nearest detection of its kind and colour",
             keys=(Key("objects", "/perception/objects", "in", "list[DetectedObject]"),
                   Key("target", "/task/target", "inout", "DetectedObject"))),
    NodeSpec("MoveArm", MoveArm, "Action",
             "moves the arm to a named target and watches the motion (no motion when the target "
             "needs none)",
             params=(Param("target", "string", REQUIRED,
                           "; ".join(f"{k}: {doc}" for k, doc in TARGETS.items()),
                           choices=tuple(TARGETS)),
                     Param("dz", "double", 0.0, "above_grasp: how far above the grasp, m"),
                     Param("pose", "key", None, "stored: the key of the pose",
                           arg="pose_key", value_type="np.ndarray[4x4]"),
                     Param("speed_mps", "double", None, "TCP speed (the arm's default if unset)"),
                     Param("tolerance_m", "double", 0.0,
                           "how near the target a stopped motion counts as arrived"),
                     Param("height_m", "double", None,
                           "rise, transit, lift_clear: the transit height; carry_height, "
                           "over_spot: the least carrying height, m"),
                     Param("touch_n", "double", None,
                           "a guarded move: stop, as arrived, once the wrist F/T's force "
                           "changed by this many newtons from its value at the start"),
                     Param("stage", "string", None,
                           "the grasp attempt's stage this motion is: it reports the stage, "
                           "and why it failed, on /grasp/stage"),
                     Param("joint_space", "bool", False,
                           "plan the move in joint space: an IK posture whose straight joint "
                           "path keeps the arm clear of itself and of the table, sent as a "
                           "joint move capped at speed_mps (a Cartesian move leaves the "
                           "posture on the way to the arm's own IK)")),
             extra_reads=lambda v: MoveArm.reads(v["target"], v["pose"])
             if v["target"] in TARGETS else (),
             extra_writes=lambda v: MoveArm.writes(v["stage"])),
    NodeSpec("ComputeHandoverPose", ComputeHandoverPose, "Action",
             "where to present the object: within the person's comfortable reach, between "
             "waist and chest, clear of their body",
             keys=(Key("pose", "/handover/pose", "out", "np.ndarray[4x4]"),
                   Key("grasp", "/grasp/active", "in", "Grasp", "the grasp that holds it"),
                   Key("target", "/task/target", "in", "DetectedObject"))),
    NodeSpec("TakenHold", TakenHold, "Action",
             "RUNNING until the person takes hold of the held object (their hand at it, the "
             "wrist load away from its weight); beside a carry it stops the arm there",
             params=(Param("pull_n", "double", 3.0, "load change that is a hold (N)"),
                     Param("sustain_s", "double", 0.1, "for this long")),
             keys=(EXECUTION_IN,)),
    NodeSpec("HandOver", HandOver, "Action",
             "presents the object and releases it only on the person's pull",
             params=(Param("take_timeout_s", "double", 10.0, "seconds to wait for the pull"),
                     Param("re_present", "bool", False, "end (reason moved) when the person "
                           "moved to where a new presentation reaches them")),
             keys=(Key("result", "/handover/result", "out", "HandoverResult"),
                   Key("outcome", "/task/outcome", "out", "str", "not_taken on a timeout"),
                   EXECUTION_IN,
                   Key("grasp", "/grasp/active", "in", "Grasp", "the grasp that holds it"),
                   Key("target", "/task/target", "in", "DetectedObject"))),
    NodeSpec("PersonMoved", PersonMoved, "Condition",
             "SUCCESS when the last presentation ended because the person moved to where a "
             "new one reaches them",
             keys=(Key("result", "/handover/result", "in", "HandoverResult"),)),
    NodeSpec("OpenGripper", OpenGripper, "Action", "opens the gripper"),
    NodeSpec("HoldingSomething", HoldingSomething, "Condition",
             "SUCCESS when the gripper holds an object"),
)

REGISTRY: dict[str, NodeSpec] = {spec.id: spec for spec in SPECS}

# Keys written outside the tree, so a behaviour may read them before any behaviour writes
# them: the safety layer's (``safety_board()``, which the tick runner creates with their
# defaults before the first tick; the console's emergency stop and scenario events press
# it through ``press_estop``).
EXTERNAL_WRITERS = {
    "/safety/estop": "the safety layer (the runner sets it up; operator and scenario e-stops)",
    "/safety/stop_requested": "the safety layer (the runner sets it up)",
    "/safety/status": "the safety layer (the runner sets it up)",
    "/safety/presenting": "the safety layer (the runner sets it up)",
}

# The guard that must be the root's first child, in this order.
SAFETY_GUARD = ("EmergencyStop", "ContactForceLimit", "SpeedAndSeparation", "MakeWay")
