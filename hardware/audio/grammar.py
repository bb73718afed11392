"""The recognition grammar: command phrasings + the object words on the table + yes/no/stop/cancel.

One description (``RULES``) yields both the JSGF text for PocketSphinx and a regular expression
that tells whether a hypothesis is a *complete* sentence of the grammar: the grammar decoder
returns partial answers ("bring me the red") when no path reaches the end, and those must not
pass as commands.
"""

from __future__ import annotations

import re
from collections.abc import Iterable

COLORS = ("red", "green", "blue", "yellow", "orange", "purple")
KINDS = ("cup", "ball", "box", "bottle", "can")

#: rule name → alternatives; "<name>" refers to a rule, "[...]" is optional (no nesting).
RULES: dict[str, list[str]] = {
    "utt": ["<request>", "<answer>", "<stop>", "<cancel>", "<greet>", "<help>"],
    "polite": ["please", "robot", "could you", "can you", "would you", "will you",
               "robot please", "please could you", "robot could you", "robot can you",
               "could you please", "can you please"],
    "verb": ["bring me", "bring", "give me", "hand me", "pass me", "get me", "fetch",
             "fetch me", "pick up", "grab", "grab me", "i would like", "i want", "i need",
             "could i have", "can i have", "may i have", "i would love", "hand over",
             "pass", "give", "take"],
    "object": ["the [<color>] <kind>", "<color> <kind>", "a <kind>", "the <color> one"],
    "request": ["[<polite>] <verb> <object> [please] [to me] [for me]",
                "<object> [please]", "[no] the <color> one [please]", "yes the <color> <kind>"],
    "answer": ["yes [please]", "yeah", "yep", "sure", "correct", "that's right",
               "go ahead", "no [thanks]", "nope", "no thank you", "that's wrong", "wrong one"],
    "stop": ["stop [now]", "stop stop", "please stop", "halt", "freeze"],
    "cancel": ["cancel [that]", "never mind", "forget it"],
    "greet": ["hello [robot]", "hi [robot]", "hey robot", "good morning"],
    "help": ["help", "what can you do", "help me"],
}


def _words(items: Iterable[str]) -> list[str]:
    out = []
    for it in items:
        w = re.sub(r"[^a-z' ]+", " ", (it or "").lower()).strip()
        if w and w not in out:
            out.append(w)
    return out


def _rules(colors: Iterable[str], kinds: Iterable[str]) -> dict[str, list[str]]:
    rules = dict(RULES)
    rules["color"] = _words(colors) or list(COLORS)
    rules["kind"] = _words(kinds) or list(KINDS)
    return rules


def build_jsgf(colors: Iterable[str] = COLORS, kinds: Iterable[str] = KINDS) -> str:
    """The JSGF grammar text for the given object words."""
    rules = _rules(colors, kinds)
    lines = ["#JSGF V1.0;", "grammar handover;"]
    for name, alts in rules.items():
        body = " | ".join(f"( {a} )" if " " in a else a for a in alts)
        lines.append(f"{'public ' if name == 'utt' else ''}<{name}> = {body};")
    return "\n".join(lines) + "\n"


def grammar_regex(colors: Iterable[str] = COLORS, kinds: Iterable[str] = KINDS) -> re.Pattern:
    """A regex accepting exactly the sentences of :func:`build_jsgf`'s grammar."""
    rules = _rules(colors, kinds)
    cache: dict[str, str] = {}

    def expand(name: str) -> str:
        if name not in cache:
            cache[name] = "(?:" + "|".join(alt(a) for a in rules[name]) + ")"
        return cache[name]

    def alt(text: str) -> str:
        out = []
        for token in re.findall(r"\[[^\]]+\]|<\w+>|[^\s\[\]<>]+", text):
            if token.startswith("["):
                out.append("(?:" + alt(token[1:-1]) + ")?")
            elif token.startswith("<"):
                out.append(expand(token[1:-1]))
            else:
                out.append(re.escape(token) + " ")
        return "".join(out)

    return re.compile("^" + expand("utt") + "$")


def in_grammar(text: str, pattern: re.Pattern) -> bool:
    """Whether ``text`` is a complete sentence of the grammar ``pattern`` came from."""
    t = " ".join(text.split())
    return bool(t) and pattern.match(t + " ") is not None
