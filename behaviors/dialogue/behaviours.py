"""py_trees behaviours of the dialogue stage: Listen, Understand, Clarify, Confirm, Say.

Lifecycle (DESIGN.md): ``__init__`` is cheap (name, blackboard keys); ``setup(hal=..., clock=...)``
takes the speech devices (``hal.speech_in``, ``hal.speech_out``) and an optional clock (seconds,
sim time in lockstep runs) for turn stamps; ``initialise`` starts speaking/listening;
``update`` polls and never blocks, and always sets ``feedback_message``; ``terminate(INVALID)``
interrupts speech and cancels listening.

Blackboard (absolute keys):

- ``/perception/objects`` (read; key configurable): the objects on the table, each with
  ``.kind`` and ``.color``.
- ``/dialogue/turns`` (list[Turn]): every turn, person and robot, for the run record.
- ``/dialogue/heard`` (Heard), ``/dialogue/parse`` (Parse): the last utterance.
- ``/dialogue/context`` (DialogueContext), ``/dialogue/resolution`` (Resolution).
- ``/dialogue/target`` (Target | None): the object agreed on.
- ``/safety/stop_requested`` (bool): set whenever a heard utterance parses as stop.
- ``/task/outcome`` (str | None): ``declined`` (no, cancel, or silence when asked),
  ``not_found`` (nothing on the table matches), ``failed`` (no request after several turns).

Consent: Confirm succeeds only on a yes; the robot never grasps without one.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import py_trees
from py_trees.common import Access, Status

from behaviors.dialogue.resolve import (
    AMBIGUOUS,
    NOT_FOUND,
    RESOLVED,
    DialogueContext,
    Resolution,
    confirm_question,
    describe,
    reply_to,
    resolve,
)
from behaviors.dialogue.texts import COMPOSERS
from behaviors.work import fails_on_hardware_error
from language.parse import Parse, parse

STOP_KEY = "/safety/stop_requested"
TURNS_KEY = "/dialogue/turns"
HEARD_KEY = "/dialogue/heard"
PARSE_KEY = "/dialogue/parse"
CONTEXT_KEY = "/dialogue/context"
RESOLUTION_KEY = "/dialogue/resolution"
TARGET_KEY = "/dialogue/target"
OUTCOME_KEY = "/task/outcome"
OBJECTS_KEY = "/perception/objects"

DEFAULT_TIMEOUT_S = 8.0
#: A request heard with less confidence than this is checked ("Did you say ...?") before it
#: is acted on. The confidence is the recogniser's probability of having heard it right
#: (``hardware/audio/engines.py``); typed text has 1. At 0.9, on the tuning voices and rooms,
#: 0.4 % of requests were acted on with a wrong object and 36 % were checked.
CHECK_BELOW = 0.9


@dataclass
class Turn:
    """One turn of the conversation: what the person said (with confidence and parse) or what
    the robot replied."""

    speaker: str  # "person" | "robot"
    stage: str  # the behaviour that took the turn
    heard: str | None = None
    confidence: float | None = None
    parse: Parse | None = None
    reply: str | None = None
    source: str = ""
    decode_s: float = 0.0
    stamp_s: float = 0.0

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class Target:
    """The object the person asked for: index into the perceived objects, its description and
    the object itself."""

    index: int
    kind: str | None
    color: str | None
    obj: Any = None

    @property
    def description(self) -> str:
        return describe(self)


class _Exchange:
    """Say a prompt (optional), then listen; on silence re-prompt up to ``reprompts`` times.
    ``step()`` never blocks: it returns None while running, then the Heard (empty text when
    silent after every re-prompt)."""

    def __init__(self, owner: _DialogueBehaviour, timeout_s: float, reprompts: int,
                 reprompt_prefix: str) -> None:
        self.owner = owner
        self.timeout_s = timeout_s
        self.reprompts = reprompts
        self.prefix = reprompt_prefix
        self.phase = "idle"
        self.prompt: str | None = None
        self.said: str | None = None
        self.left = reprompts

    def start(self, prompt: str | None, reset: bool = True) -> None:
        if reset:
            self.left = self.reprompts
        self.prompt = prompt
        self.said = prompt
        if prompt:
            self.owner.say(prompt)
            self.phase = "speaking"
        else:
            self._listen()

    def _listen(self) -> None:
        self.owner.speech_in.set_vocabulary(self.owner.vocabulary())
        set_context = getattr(self.owner.speech_in, "set_context", None)
        if set_context is not None:  # what was asked: the recogniser expects its answers
            set_context(self.owner.expecting)
        self.owner.speech_in.listen(self.timeout_s)
        self.phase = "listening"

    def step(self):
        if self.phase == "speaking":
            if self.owner.speech_out.progress().done:
                self._listen()
            return None
        if self.phase == "listening":
            heard = self.owner.speech_in.poll()
            if heard is None:
                return None
            if not heard.text.strip():
                self.owner.log_silence()
            if not heard.text.strip() and self.left > 0:
                self.left -= 1
                again = f"{self.prefix} {self.prompt}" if self.prompt else self.prefix
                self.start(again.strip(), reset=False)
                return None
            self.phase = "done"
            return heard
        return None

    @property
    def feedback(self) -> str:
        if self.phase == "speaking":
            return f"saying: {self.said}"
        if self.phase == "listening":
            return f"listening (timeout {self.timeout_s:.0f} s)"
        return self.phase

    def cancel(self) -> None:
        if self.phase == "speaking":
            self.owner.speech_out.interrupt()
        elif self.phase == "listening":
            self.owner.speech_in.cancel()
        self.phase = "idle"


class _DialogueBehaviour(py_trees.behaviour.Behaviour):
    """Shared plumbing: devices, blackboard, turn log, stop detection. ``expecting`` is what
    the behaviour asks for, passed to the speech input before each listen (``request``,
    ``answer``, ``clarify``)."""

    expecting: str | None = "request"

    def __init__(self, name: str, objects_key: str = OBJECTS_KEY,
                 timeout_s: float = DEFAULT_TIMEOUT_S, reprompts: int = 1) -> None:
        super().__init__(name=name)
        self.objects_key = objects_key
        self.timeout_s = timeout_s
        self.reprompts = reprompts
        self.speech_in = None
        self.speech_out = None
        self.clock: Callable[[], float] = time.monotonic
        self.bb = self.attach_blackboard_client(name=name)
        self.bb.register_key(key=objects_key, access=Access.READ)
        for key in (STOP_KEY, TURNS_KEY, HEARD_KEY, PARSE_KEY, CONTEXT_KEY, RESOLUTION_KEY,
                    TARGET_KEY, OUTCOME_KEY):
            self.bb.register_key(key=key, access=Access.WRITE)
        self.exchange: _Exchange | None = None

    # -- lifecycle
    def setup(self, **kwargs: Any) -> None:
        hal = kwargs.get("hal")
        if hal is None or not hasattr(hal, "speech_in") or not hasattr(hal, "speech_out"):
            raise RuntimeError(f"{self.name}: setup needs hal=... with speech_in and speech_out")
        self.speech_in, self.speech_out = hal.speech_in, hal.speech_out
        self.clock = kwargs.get("clock") or getattr(hal, "now", time.monotonic)
        for key, default in ((TURNS_KEY, []), (STOP_KEY, False), (OUTCOME_KEY, None),
                             (CONTEXT_KEY, DialogueContext()), (TARGET_KEY, None)):
            if not self.bb.exists(key):
                self.bb.set(key, default)

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID and self.exchange is not None:
            self.exchange.cancel()
            self.feedback_message = "cancelled"

    # -- helpers
    def _get(self, key: str, default: Any = None) -> Any:
        return self.bb.get(key) if self.bb.exists(key) else default

    def objects(self) -> list:
        return list(self._get(self.objects_key, None) or [])

    def vocabulary(self) -> list[str]:
        words: list[str] = []
        for o in self.objects():
            words += [w for w in (getattr(o, "color", None), getattr(o, "kind", None)) if w]
        return words

    def context(self) -> DialogueContext:
        ctx = self._get(CONTEXT_KEY)
        if ctx is None:
            ctx = DialogueContext()
            self.bb.set(CONTEXT_KEY, ctx)
        return ctx

    def _log(self, turn: Turn) -> None:
        turns = list(self._get(TURNS_KEY, []) or [])
        turns.append(turn)
        self.bb.set(TURNS_KEY, turns)

    def say(self, text: str) -> None:
        """Start saying ``text`` (returns at once) and log the robot's turn."""
        self.speech_out.say(text)
        self._log(Turn("robot", self.name, reply=text, stamp_s=self.clock()))

    def log_silence(self) -> None:
        self._log(Turn("person", self.name, heard="", confidence=0.0, source="timeout",
                       stamp_s=self.clock()))

    def hear(self, heard) -> Parse:
        """Parse and log an utterance; a stop raises the safety flag and silences the robot."""
        p = parse(heard.text, kinds=[o.kind for o in self.objects() if getattr(o, "kind", None)])
        self._log(Turn("person", self.name, heard=heard.text, confidence=heard.confidence,
                       parse=p, source=heard.source, decode_s=heard.decode_s,
                       stamp_s=self.clock()))
        self.bb.set(HEARD_KEY, heard)
        self.bb.set(PARSE_KEY, p)
        if p.intent == "stop":
            self.bb.set(STOP_KEY, True)
            self.speech_out.interrupt()
        return p

    def outcome(self, outcome: str, reply: str | None = None) -> Status:
        """End the task: record ``outcome``, say ``reply`` (not waited for), fail."""
        self.bb.set(OUTCOME_KEY, outcome)
        if reply:
            self.say(reply)
        return Status.FAILURE

    def new_exchange(self, reprompt_prefix: str = "Sorry, I didn't hear you.") -> _Exchange:
        self.exchange = _Exchange(self, self.timeout_s, self.reprompts, reprompt_prefix)
        return self.exchange

    def set_target(self, res: Resolution) -> Target:
        objs = self.objects()
        obj = objs[res.target]
        target = Target(res.target, getattr(obj, "kind", None), getattr(obj, "color", None), obj)
        self.bb.set(TARGET_KEY, target)
        return target

    def _stopped(self) -> Status:
        self.feedback_message = "stop requested"
        return Status.FAILURE


@fails_on_hardware_error
class Listen(_DialogueBehaviour):
    """Listen for one utterance (optionally after saying ``prompt``); on silence re-prompt
    ``reprompts`` times, then fail with ``/task/outcome`` = ``silence_outcome``. SUCCESS once
    something was heard (in ``/dialogue/heard`` and ``/dialogue/parse``); FAILURE on stop."""

    def __init__(self, name: str = "Listen", prompt: str | None = None,
                 timeout_s: float = DEFAULT_TIMEOUT_S, reprompts: int = 1,
                 reprompt: str = "Sorry, I didn't hear you. What would you like me to bring?",
                 silence_outcome: str = "declined", objects_key: str = OBJECTS_KEY) -> None:
        super().__init__(name, objects_key, timeout_s, reprompts)
        self.prompt = prompt
        self.reprompt = reprompt
        self.silence_outcome = silence_outcome

    def initialise(self) -> None:
        ex = self.new_exchange(self.reprompt)
        ex.prompt = self.prompt
        ex.start(self.prompt)
        # The re-prompt replaces the prompt rather than prefixing it.
        ex.prefix, ex.prompt = self.reprompt, None
        self.feedback_message = ex.feedback

    def update(self) -> Status:
        heard = self.exchange.step()
        if heard is None:
            self.feedback_message = self.exchange.feedback
            return Status.RUNNING
        if not heard.text.strip():
            self.feedback_message = f"no answer after {self.reprompts} re-prompt(s)"
            return self.outcome(self.silence_outcome)
        p = self.hear(heard)
        if p.intent == "stop":
            return self._stopped()
        self.feedback_message = f"heard '{heard.text}' ({p.intent})"
        return Status.SUCCESS


@fails_on_hardware_error
class Understand(_DialogueBehaviour):
    """Turn the last utterance into a target. A request that matches one object → SUCCESS with
    ``/dialogue/target``; several → SUCCESS with an ambiguous ``/dialogue/resolution`` (Clarify
    asks); none → says what is on the table, ``not_found``. Greetings, help and anything else
    get a reply and another listen, up to ``max_turns`` times.

    A request heard with a confidence under ``check_below`` (the recogniser's probability
    that it heard right) is checked first: "Did you say the green ball?". Yes: it stands; no:
    "Sorry. What would you like me to bring?" (a turn); a new request in the answer replaces
    it ("no, the blue ball")."""

    def __init__(self, name: str = "Understand", max_turns: int = 3,
                 timeout_s: float = DEFAULT_TIMEOUT_S, reprompts: int = 1,
                 check_below: float = CHECK_BELOW, objects_key: str = OBJECTS_KEY) -> None:
        super().__init__(name, objects_key, timeout_s, reprompts)
        self.max_turns = max_turns
        self.check_below = check_below
        self._turns_left = max_turns
        self._pending: Parse | None = None
        self._confidence = 1.0  # of the pending utterance
        self._checking: Parse | None = None  # the request "Did you say ...?" asks about

    def initialise(self) -> None:
        self.exchange = None
        self.expecting = "request"
        self._checking = None
        self._turns_left = self.max_turns
        self._pending = self._get(PARSE_KEY)
        heard = self._get(HEARD_KEY)
        self._confidence = 1.0 if heard is None else heard.confidence
        self.feedback_message = "understanding"

    def update(self) -> Status:
        if self.exchange is not None:
            heard = self.exchange.step()
            if heard is None:
                self.feedback_message = self.exchange.feedback
                return Status.RUNNING
            self.exchange = None
            if not heard.text.strip():
                self.feedback_message = "no request heard"
                return self.outcome("declined")
            answer, self._confidence = self.hear(heard), heard.confidence
            checked, self._checking, self.expecting = self._checking, None, "request"
            if checked is not None and answer.intent == "yes":
                answer, self._confidence = checked, 1.0
            elif checked is not None and answer.intent == "no":
                return self._ask_again("Sorry. What would you like me to bring?",
                                       "the check was answered no")
            self._pending = answer
        p = self._pending
        if p is None:
            self.feedback_message = "nothing heard yet"
            return Status.FAILURE
        if p.intent == "stop":
            return self._stopped()
        if p.intent == "cancel":
            self.feedback_message = "cancelled by the person"
            return self.outcome("declined", "Okay, never mind.")
        if p.intent == "request" and self._confidence < self.check_below and (p.color or p.kind):
            return self._check(p)
        if p.intent == "request":
            return self._resolve(p)
        return self._ask_again(reply_to(p, self.objects()), f"replied to '{p.intent}'")

    def _ask_again(self, reply: str, why: str) -> Status:
        if self._turns_left <= 0:
            self.feedback_message = f"no request after {self.max_turns} turns"
            return self.outcome("failed", "Sorry, I couldn't understand what you want.")
        self._turns_left -= 1
        self.new_exchange("Sorry, I didn't hear you.").start(reply)
        self.feedback_message = f"{why}, listening again"
        return Status.RUNNING

    def _check(self, p: Parse) -> Status:
        """"Did you say the green ball?": a request heard with low confidence."""
        if self._turns_left <= 0:
            self.feedback_message = f"no request after {self.max_turns} turns"
            return self.outcome("failed", "Sorry, I couldn't understand what you want.")
        self._turns_left -= 1
        question = f"Did you say the {' '.join(w for w in (p.color, p.kind or 'one') if w)}?"
        self._checking, self.expecting = p, "answer"
        self.new_exchange("Sorry, I didn't hear you.").start(question)
        self.feedback_message = f"checking (confidence {self._confidence:.2f}): {question}"
        return Status.RUNNING

    def _resolve(self, p: Parse) -> Status:
        ctx = self.context()
        res = resolve(p, self.objects(), ctx)
        ctx.remember(res)
        self.bb.set(RESOLUTION_KEY, res)
        if res.status == RESOLVED:
            target = self.set_target(res)
            self.feedback_message = f"target: {target.description}"
            return Status.SUCCESS
        if res.status == AMBIGUOUS:
            self.bb.set(TARGET_KEY, None)
            self.feedback_message = f"ambiguous: {res.reply}"
            return Status.SUCCESS
        self.feedback_message = f"not found: {res.reply}"
        return self.outcome("not_found", res.reply)


@fails_on_hardware_error
class Clarify(_DialogueBehaviour):
    """Ask the open question of an ambiguous resolution until the answer picks one object
    (``max_attempts`` questions). SUCCESS at once when nothing is ambiguous. no/cancel or
    silence → ``declined``; an answer naming something absent → asked again."""

    expecting = "clarify"

    def __init__(self, name: str = "Clarify", max_attempts: int = 2,
                 timeout_s: float = DEFAULT_TIMEOUT_S, reprompts: int = 1,
                 objects_key: str = OBJECTS_KEY) -> None:
        super().__init__(name, objects_key, timeout_s, reprompts)
        self.max_attempts = max_attempts
        self._attempts = 0

    def initialise(self) -> None:
        self.exchange = None
        self._attempts = 0
        res: Resolution | None = self._get(RESOLUTION_KEY)
        if res is not None and res.status == AMBIGUOUS:
            self._ask(res.reply)
        else:
            self.feedback_message = "nothing to clarify"

    def _ask(self, question: str) -> None:
        self._attempts += 1
        self.new_exchange().start(question)
        self.feedback_message = f"asking: {question}"

    def update(self) -> Status:
        if self.exchange is None:
            target = self._get(TARGET_KEY)
            if target is None:
                self.feedback_message = "no target to clarify"
                return Status.FAILURE
            self.feedback_message = f"nothing to clarify: {target.description}"
            return Status.SUCCESS
        heard = self.exchange.step()
        if heard is None:
            self.feedback_message = self.exchange.feedback
            return Status.RUNNING
        if not heard.text.strip():
            self.feedback_message = "no answer to the question"
            return self.outcome("declined", "I'll stop here. Ask me again any time.")
        p = self.hear(heard)
        if p.intent == "stop":
            return self._stopped()
        if p.intent in ("cancel", "no") and not p.other:
            self.feedback_message = f"person said {p.intent}"
            return self.outcome("declined", "Okay, never mind.")
        ctx = self.context()
        pending = ctx.pending
        if p.intent == "request" or p.other or (p.ordinal is not None):
            req = p if p.intent == "request" else Parse("request", text=p.text,
                                                        ordinal=p.ordinal, other=p.other)
            res = resolve(req, self.objects(), ctx)
        else:
            res = pending or Resolution(AMBIGUOUS, reply="Which one would you like?")
        ctx.remember(res)
        self.bb.set(RESOLUTION_KEY, res)
        if res.status == RESOLVED:
            target = self.set_target(res)
            self.feedback_message = f"clarified: {target.description}"
            return Status.SUCCESS
        if res.status == NOT_FOUND:
            self.feedback_message = f"not found: {res.reply}"
            return self.outcome("not_found", res.reply)
        if self._attempts >= self.max_attempts:
            self.feedback_message = f"still ambiguous after {self._attempts} question(s)"
            return self.outcome("declined", "Sorry, I couldn't tell which one you mean.")
        self._ask(res.reply or "Which one would you like?")
        return Status.RUNNING


@fails_on_hardware_error
class Confirm(_DialogueBehaviour):
    """"Shall I bring you the red cup?" — SUCCESS only on yes. no/cancel → ``declined``;
    silence → re-asked ``reasks`` times, then counts as no (``declined``); a correction
    ("no, the blue one") changes the target and asks again; anything else is asked again up
    to ``max_unclear`` times, then ``declined``."""

    expecting = "answer"

    def __init__(self, name: str = "Confirm", reasks: int = 1, max_unclear: int = 2,
                 timeout_s: float = DEFAULT_TIMEOUT_S, objects_key: str = OBJECTS_KEY) -> None:
        super().__init__(name, objects_key, timeout_s, reasks)
        self.max_unclear = max_unclear
        self._unclear = 0
        self._question = ""

    def initialise(self) -> None:
        self.exchange = None
        self._unclear = 0
        target = self._get(TARGET_KEY)
        if target is None:
            self.feedback_message = "no target to confirm"
            return
        self._ask(confirm_question(target))

    def _ask(self, question: str, prefix: str = "") -> None:
        self._question = question
        ex = self.new_exchange("Sorry, I didn't hear you.")
        ex.start(f"{prefix} {question}".strip())
        ex.prompt = question
        self.feedback_message = f"asking: {question}"

    def update(self) -> Status:
        if self.exchange is None:
            self.feedback_message = "no target to confirm"
            return Status.FAILURE
        heard = self.exchange.step()
        if heard is None:
            self.feedback_message = self.exchange.feedback
            return Status.RUNNING
        if not heard.text.strip():
            self.feedback_message = "no answer: taken as no"
            return self.outcome("declined", "I'll take that as a no.")
        p = self.hear(heard)
        if p.intent == "stop":
            return self._stopped()
        target: Target = self._get(TARGET_KEY)
        if p.intent == "yes":
            self.feedback_message = f"confirmed: {target.description}"
            return Status.SUCCESS
        if p.intent in ("no", "cancel") and not p.other:
            self.feedback_message = f"declined ({p.intent})"
            return self.outcome("declined", "Okay, I won't bring it.")
        if p.intent == "request" or p.other:
            ctx = self.context()
            ctx.last_target = target.index
            req = p if p.intent == "request" else Parse("request", text=p.text, other=True)
            res = resolve(req, self.objects(), ctx)
            if res.status == RESOLVED and res.target == target.index and p.affirmed:
                self.feedback_message = f"confirmed: {target.description}"
                return Status.SUCCESS
            if res.status == RESOLVED:
                ctx.remember(res)
                self.bb.set(RESOLUTION_KEY, res)
                new = self.set_target(res)
                return self._again(confirm_question(new), "")
            if res.status == NOT_FOUND:
                return self._again(self._question, res.reply or "")
        return self._again(self._question, "Please answer yes or no.")

    def _again(self, question: str, prefix: str) -> Status:
        self._unclear += 1
        if self._unclear > self.max_unclear:
            self.feedback_message = "no clear yes: taken as no"
            return self.outcome("declined", "I'll take that as a no.")
        self._ask(question, prefix)
        return Status.RUNNING


@fails_on_hardware_error
class Say(_DialogueBehaviour):
    """Say a sentence: ``text``, or the string at blackboard ``text_key``, or the one the
    composer named ``compose`` makes from the blackboard (``behaviors.dialogue.texts``).
    SUCCESS when said (at once with ``wait=False``); FAILURE when interrupted."""

    def __init__(self, name: str = "Say", text: str | None = None, text_key: str | None = None,
                 compose: str | None = None, wait: bool = True,
                 objects_key: str = OBJECTS_KEY) -> None:
        super().__init__(name, objects_key)
        if text is None and text_key is None and compose is None:
            raise ValueError("Say needs text, text_key or compose")
        if compose is not None and compose not in COMPOSERS:
            raise ValueError(f"compose must be one of {', '.join(COMPOSERS)}, not {compose!r}")
        self.text, self.text_key, self.compose, self.wait = text, text_key, compose, wait
        reads = ([text_key] if text_key else []) + list(COMPOSERS[compose].reads if compose else [])
        for key in reads:
            if key not in self.bb.write:
                self.bb.register_key(key=key, access=Access.READ)
        self._saying = False

    def initialise(self) -> None:
        text = self.text
        if self.text_key:
            text = self._get(self.text_key, None)
        if self.compose:
            text = COMPOSERS[self.compose].compose(self._get)
        self._text = str(text or "")
        self._saying = bool(self._text)
        if self._saying:
            self.say(self._text)
        self.feedback_message = f"saying: {self._text}"

    def update(self) -> Status:
        if not self._saying:
            self.feedback_message = "nothing to say"
            return Status.SUCCESS
        if not self.wait:
            self.feedback_message = f"said (not waiting): {self._text}"
            return Status.SUCCESS
        prog = self.speech_out.progress()
        if not prog.done:
            self.feedback_message = f"saying: {self._text}"
            return Status.RUNNING
        self._saying = False
        if prog.interrupted:
            self.feedback_message = f"interrupted: {self._text}"
            return Status.FAILURE
        self.feedback_message = f"said: {self._text}"
        return Status.SUCCESS

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID and self._saying:
            self.speech_out.interrupt()
            self._saying = False
            self.feedback_message = "interrupted"

