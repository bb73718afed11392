"""The recognition grammar: command phrasings + the object words on the table + yes/no/stop/cancel.

One description (``RULES``) yields both the JSGF text for PocketSphinx and a regular expression
that tells whether a hypothesis is a *complete* sentence of the grammar: the grammar decoder
returns partial answers ("bring me the red") when no path reaches the end, and those must not
pass as commands.
"""

from __future__ import annotations

import re
from collections.abc import Iterable

from language.vocabulary import COLORS, KINDS

#: rule name → alternatives; "<name>" refers to a rule, "[...]" is optional (no nesting).
RULES: dict[str, list[str]] = {
    "utt": ["<request>", "<yes>", "<no>", "<stop>", "<cancel>", "<greet>", "<help>"],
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
    "stop": ["stop [now]", "stop stop", "please stop", "halt", "freeze"],
    "cancel": ["cancel [that]", "never mind", "forget it"],
    "greet": ["hello [robot]", "hi [robot]", "hey robot", "good morning"],
    "help": ["help", "what can you do", "help me"],
    # Context rules: what a person says when the robot asked a yes/no question ("Shall I bring
    # you the red cup?") or which-one question ("Which cup, the red one or the blue one?").
    "ask": ["[<polite>] <verb> <object> [please] [to me] [for me]", "<object> [please]"],
    "yes": ["yes [please]", "yes thank you", "yes thanks", "yeah", "yep", "sure", "okay",
            "all right", "correct", "that's right", "that's correct", "right", "go ahead",
            "please do", "do it", "of course", "sounds good", "yes it is"],
    "no": ["no [thanks]", "no thank you", "nope", "that's wrong", "wrong one", "not that one",
           "no way", "not really"],
    "correction": ["[no] [<verb>] <object> [please] [instead]",
                   "yes [<verb>] <object> [please]"],
    "pick": ["[<verb>] <object> [please]", "the <ordinal> one [please]"],
    "ordinal": ["first", "second", "third", "last"],
}

#: The sentences a dialogue state listens for (``utt`` is any of them). ``request``: asked what
#: to bring; ``answer``: asked yes or no; ``clarify``: asked which one. Stop and cancel are
#: in every context: they may be said at any moment.
CONTEXTS: dict[str, list[str]] = {
    "any": list(RULES["utt"]),
    "request": ["<ask>", "<stop>", "<cancel>", "<greet>", "<help>"],
    "answer": ["<yes>", "<no>", "<correction>", "<stop>", "<cancel>"],
    "clarify": ["<pick>", "<no>", "<stop>", "<cancel>", "<help>"],
}


def _words(items: Iterable[str]) -> list[str]:
    out = []
    for it in items:
        w = re.sub(r"[^a-z' ]+", " ", (it or "").lower()).strip()
        if w and w not in out:
            out.append(w)
    return out


def _rules(colors: Iterable[str], kinds: Iterable[str],
           context: str = "any") -> dict[str, list[str]]:
    if context not in CONTEXTS:
        raise ValueError(f"unknown grammar context {context!r} "
                         f"(allowed: {', '.join(CONTEXTS)})")
    rules = dict(RULES)
    rules["utt"] = list(CONTEXTS[context])
    rules["color"] = _words(colors) or list(COLORS)
    rules["kind"] = _words(kinds) or list(KINDS)
    return rules


def _used(rules: dict[str, list[str]]) -> list[str]:
    """The rules reachable from ``utt``, in RULES order (JSGF needs no unused ones)."""
    seen, todo = set(), ["utt"]
    while todo:
        name = todo.pop()
        if name not in seen:
            seen.add(name)
            todo += re.findall(r"<(\w+)>", " ".join(rules[name]))
    return [n for n in rules if n in seen]


def build_jsgf(colors: Iterable[str] = COLORS, kinds: Iterable[str] = KINDS,
               context: str = "any") -> str:
    """The JSGF grammar text for the given object words and dialogue context."""
    rules = _rules(colors, kinds, context)
    lines = ["#JSGF V1.0;", "grammar handover;"]
    for name in _used(rules):
        alts = rules[name]
        body = " | ".join(f"( {a} )" if " " in a else a for a in alts)
        lines.append(f"{'public ' if name == 'utt' else ''}<{name}> = {body};")
    return "\n".join(lines) + "\n"


def grammar_regex(colors: Iterable[str] = COLORS, kinds: Iterable[str] = KINDS,
                  context: str = "any") -> re.Pattern:
    """A regex accepting exactly the sentences of :func:`build_jsgf`'s grammar."""
    rules = _rules(colors, kinds, context)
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


#: Rules whose sentences name objects: not enumerable short answers.
_OPEN_RULES = {"polite", "verb", "object", "color", "kind", "ordinal"}


def short_sentences(context: str = "any") -> list[str]:
    """Every sentence of the context's grammar that names no object ("yes please", "stop",
    "never mind", "what can you do"): the intents other than a request, spelled out. The
    whisper verifier offers them as alternatives to what PocketSphinx heard."""
    rules = _rules(COLORS, KINDS, context)

    def expand(text: str) -> list[str] | None:
        outs = [""]
        for token in re.findall(r"\[[^\]]+\]|<\w+>|[^\s\[\]<>]+", text):
            if token.startswith("["):
                inner = expand(token[1:-1])
                if inner is None:
                    return None
                options = [""] + inner
            elif token.startswith("<"):
                name = token[1:-1]
                if name in _OPEN_RULES:
                    return None
                options = []
                for a in rules[name]:
                    sub = expand(a)
                    options += sub or []
                if not options:
                    return None
            else:
                options = [token]
            outs = [f"{o} {x}".strip() for o in outs for x in options]
        return outs

    out: list[str] = []
    for top in rules["utt"]:
        for s in expand(top) or []:
            if s and s not in out:
                out.append(s)
    return out
