"""Reference resolution: which object on the table a request means, and what to say back.

Pure Python, no py_trees. Table objects are anything with ``.kind`` and ``.color`` attributes
(str or None), e.g. the perception stage's ``DetectedObject``; targets are indices into the list
given. A unique match becomes the target, several become a question that names the candidates
("Which cup, the red one or the blue one?"), none becomes a reply that says what is on the
table. :class:`DialogueContext` carries the conversation across turns ("that one", "it",
"the blue one" as an answer to a question).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

from language.parse import Parse, canonical_color, canonical_kind

RESOLVED = "resolved"
AMBIGUOUS = "ambiguous"
NOT_FOUND = "not_found"
NO_REQUEST = "no_request"


class TableObject(Protocol):
    """What resolution needs of a perceived object."""

    kind: str | None
    color: str | None


@dataclass(frozen=True)
class Resolution:
    """The outcome of resolving one request against the table."""

    status: str  # resolved | ambiguous | not_found | no_request
    target: int | None = None  # index into the objects, when resolved
    candidates: tuple[int, ...] = ()  # indices still in question, when ambiguous
    kind: str | None = None  # the description as understood, context merged in
    color: str | None = None
    reply: str | None = None  # what the robot says: the question, or what is on the table

    @property
    def clarify(self) -> str | None:
        """The question (or not-found reply) the robot would say, else None."""
        return self.reply if self.status in (AMBIGUOUS, NOT_FOUND) else None


@dataclass
class DialogueContext:
    """What earlier turns established: the open question, the last target, what was named."""

    pending: Resolution | None = None  # the last ambiguous resolution (a question is open)
    last_target: int | None = None
    mentioned: list[int] = field(default_factory=list)  # objects the robot last named

    def remember(self, res: Resolution) -> None:
        """Fold a resolution into the context."""
        if res.status == AMBIGUOUS:
            self.pending = res
            self.mentioned = list(res.candidates)
        elif res.status == RESOLVED:
            self.pending = None
            self.last_target = res.target
            self.mentioned = [res.target] if res.target is not None else []
        elif res.status == NOT_FOUND:
            self.pending = None


# ---------------------------------------------------------------- wording


def _kind(obj: TableObject) -> str | None:
    return canonical_kind(getattr(obj, "kind", None))


def _color(obj: TableObject) -> str | None:
    return canonical_color(getattr(obj, "color", None))


def describe(obj: TableObject) -> str:
    """"red cup"; "cup" without a colour; "red object" without a kind."""
    kind = _kind(obj) or "object"
    color = _color(obj)
    return f"{color} {kind}" if color else kind


def _article(phrase: str) -> str:
    return ("an " if phrase[:1] in "aeiou" else "a ") + phrase


def join_or(items: Sequence[str], conj: str = "or") -> str:
    """["a", "b", "c"] → "a, b or c"."""
    items = list(items)
    if len(items) <= 1:
        return "".join(items)
    return ", ".join(items[:-1]) + f" {conj} " + items[-1]


def table_summary(objects: Sequence[TableObject]) -> str:
    """"I can see a red cup and a blue ball." (or that the table is empty)."""
    if not objects:
        return "I can't see anything on the table."
    return "I can see " + join_or([_article(describe(o)) for o in objects], "and") + "."


def confirm_question(obj: TableObject) -> str:
    """"Shall I bring you the red cup?"."""
    return f"Shall I bring you the {describe(obj)}?"


def _question(objects: Sequence[TableObject], cands: Sequence[int]) -> str:
    kinds = {_kind(objects[i]) for i in cands}
    colors = {_color(objects[i]) for i in cands}
    descs = list(dict.fromkeys(describe(objects[i]) for i in cands))
    if len(kinds) == 1 and None not in kinds and None not in colors and len(colors) == len(descs):
        kind = next(iter(kinds))
        names = [f"the {_color(objects[i])} one" for i in cands]
        return f"Which {kind}, {join_or(list(dict.fromkeys(names)))}?"
    if len(colors) == 1 and None not in colors and None not in kinds and len(kinds) == len(descs):
        color = next(iter(colors))
        return f"Which {color} one, {join_or([f'the {d.split()[-1]}' for d in descs])}?"
    return f"Which one do you mean, {join_or([f'the {d}' for d in descs])}?"


def not_found_reply(kind: str | None, color: str | None, objects: Sequence[TableObject]) -> str:
    """"I can't see a green cup. I can see a red cup and a blue ball."."""
    wanted = " ".join(x for x in (color, kind or ("one" if color else "object")) if x)
    if not objects:
        return f"I can't see {_article(wanted)}; there is nothing on the table."
    return f"I can't see {_article(wanted)}. {table_summary(objects)}"


# ---------------------------------------------------------------- resolution


def _matches(objects: Sequence[TableObject], kind: str | None, color: str | None,
             among: Sequence[int] | None = None) -> list[int]:
    idx = range(len(objects)) if among is None else among
    return [i for i in idx
            if (kind is None or _kind(objects[i]) == kind)
            and (color is None or _color(objects[i]) == color)]


def _decide(objects: Sequence[TableObject], cands: list[int], kind: str | None,
            color: str | None) -> Resolution:
    """One match → resolved; several that words can tell apart → a question."""
    if len(cands) == 1:
        return Resolution(RESOLVED, cands[0], tuple(cands), kind, color)
    if len({describe(objects[i]) for i in cands}) == 1:
        # Indistinguishable by name (two red cups): take the first; the confirmation names it.
        return Resolution(RESOLVED, cands[0], tuple(cands), kind, color)
    return Resolution(AMBIGUOUS, None, tuple(cands), kind, color, _question(objects, cands))


def resolve(parse: Parse, objects: Sequence[TableObject],
            context: DialogueContext | None = None) -> Resolution:
    """Resolve a parsed request against ``objects`` using and not changing ``context`` (call
    ``context.remember(result)`` to carry it on)."""
    if parse.intent != "request":
        return Resolution(NO_REQUEST)
    ctx = context or DialogueContext()
    kind, color = parse.kind, parse.color
    pending = ctx.pending
    n = len(objects)
    if n == 0:
        return Resolution(NOT_FOUND, kind=kind, color=color,
                          reply=not_found_reply(kind, color, objects))

    # "the second one" / "the other one": pick by position in the open question or context.
    if kind is None and color is None:
        pool = list(pending.candidates) if pending else list(range(n))
        if parse.ordinal is not None and -len(pool) <= parse.ordinal < len(pool):
            return _decide(objects, [pool[parse.ordinal]], None, None)
        if parse.other and ctx.last_target is not None:
            rest = [i for i in pool if i != ctx.last_target]
            if rest:
                return _decide(objects, rest, None, None)
        if parse.anaphora:
            if ctx.last_target is not None and ctx.last_target < n and not pending:
                return _decide(objects, [ctx.last_target], None, None)
            known = [i for i in ctx.mentioned if i < n]
            if len(known) == 1:
                return _decide(objects, known, None, None)
        if pending:
            # No new information: ask the open question again.
            return Resolution(AMBIGUOUS, None, pending.candidates, pending.kind, pending.color,
                              pending.reply)
        return _decide(objects, list(range(n)), None, None)

    # An answer to an open question narrows its candidates ("the blue one").
    if pending and (kind is None or kind == pending.kind or pending.kind is None):
        mk, mc = kind or pending.kind, color or pending.color
        cands = _matches(objects, mk, mc, pending.candidates)
        if cands:
            return _decide(objects, cands, mk, mc)
        cands = _matches(objects, mk, mc)
        if cands:
            return _decide(objects, cands, mk, mc)
        wanted = " ".join(x for x in (mc, mk or "one") if x)
        again = f"I can't see {_article(wanted)}. {pending.reply}"
        return Resolution(AMBIGUOUS, None, pending.candidates, pending.kind, pending.color, again)

    cands = _matches(objects, kind, color)
    if not cands:
        return Resolution(NOT_FOUND, kind=kind, color=color,
                          reply=not_found_reply(kind, color, objects))
    return _decide(objects, cands, kind, color)


def reply_to(parse: Parse, objects: Sequence[TableObject]) -> str:
    """What the robot says to an utterance that is not a request it can act on."""
    if parse.intent == "greet":
        return "Hello! What would you like me to bring you? " + table_summary(objects)
    if parse.intent == "help":
        return ("I can bring you an object from the table: say for example "
                "'bring me the red cup'. " + table_summary(objects))
    if parse.intent in ("yes", "no"):
        return "What would you like me to bring you? " + table_summary(objects)
    return "Sorry, I didn't understand. What would you like me to bring you? " + table_summary(
        objects)
