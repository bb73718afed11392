"""Utterance → intent and slots (kind, colour), for typed text and recogniser output alike.

Pure Python, no py_trees: the behaviours, the ``handover parse`` command, the speech engines
(to validate hypotheses) and the benchmark all call :func:`parse`. The parser is rule based on
purpose: the vocabulary is small, the phrasings are open, and every decision must be explainable
when the robot misunderstands. It tolerates politeness, fillers, case, spacing, punctuation,
contractions, plurals and common synonyms ("mug" → cup, "tin" → can, "violet" → purple).
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from dataclasses import asdict, dataclass

from language.vocabulary import COLOR_WORDS, KIND_WORDS, OTHER_COLORS

INTENTS = ("request", "yes", "no", "stop", "cancel", "greet", "help", "unknown")

_GENERIC_NOUNS = {
    "one", "ones", "thing", "things", "object", "objects", "item", "items", "stuff", "piece",
}
_ANAPHORA = {"it", "that", "this", "them", "those", "these", "same"}
_DETERMINERS = {"the", "a", "an", "that", "this", "some", "my", "your", "one", "those", "these"}
_SUBJECTS_AFTER_MODAL = {
    "you", "i", "we", "u", "ya", "he", "she", "they", "someone", "somebody", "not", "it",
}
_ADJECTIVES = {
    "big", "small", "little", "large", "tall", "short", "left", "right", "middle", "near",
    "nearest", "far", "other", "empty", "full", "plastic", "metal", "new", "old", "round",
    "same", "closest", "second", "first", "third", "last", "whole", "tiny", "huge",
}
_PREPOSITIONS = {
    "to", "for", "from", "on", "in", "at", "by", "near", "next", "over", "under", "with",
    "please", "there", "here", "now", "again", "instead", "then", "thanks", "thank", "and",
    "or", "of", "off", "up", "down", "that", "which", "if", "so", "too",
}
_FILLERS = {
    "um", "umm", "uhm", "uh", "uhh", "er", "erm", "err", "hmm", "hm", "hmmm", "ah", "ahh",
    "eh", "oh", "ooh", "well", "so", "actually", "just", "kindly", "basically", "like_",
}
_ACTION_VERBS = {
    "bring", "brings", "give", "hand", "pass", "fetch", "get", "grab", "pick", "take",
    "deliver", "carry", "toss", "lend", "bringing", "passing", "getting", "handing", "giving",
}
_WANT_VERBS = {"want", "like", "love", "need", "have", "choose", "select", "prefer", "fancy"}
_REQUEST_VERBS = _ACTION_VERBS | _WANT_VERBS
_STRONG_STOP = {"stop", "halt", "freeze", "abort", "emergency", "whoa", "woah"}
_WEAK_STOP_PHRASES = ("hold on", "hold it", "wait", "hang on")
_CANCEL_PHRASES = (
    "cancel", "never mind", "nevermind", "forget it", "forget about it", "forget that",
    "forget the", "forget about", "scratch that", "changed my mind", "change my mind",
    "do not bother", "no need", "nothing", "call it off", "leave it", "drop it",
    "do not want anything", "not anymore", "i am good",
)
_HELP_PHRASES = (
    "help", "what can you do", "what do you do", "what can i say", "what can i ask",
    "how does this work", "how do i", "what are you", "who are you", "what is on the table",
    "what do you see", "what can you see", "what objects", "what is there", "options",
    "instructions", "commands", "what are my choices", "what do you have",
)
_GREET_PHRASES = (
    "hello", "hi", "hey", "hiya", "howdy", "greetings", "good morning", "good afternoon",
    "good evening", "good day", "yo", "how are you", "nice to meet you", "hey there",
)
_STRONG_YES = {
    "yes", "yeah", "yep", "yup", "yea", "ya", "yas", "sure", "ok", "okay", "okey", "okie",
    "alright", "correct", "affirmative", "absolutely", "definitely", "certainly", "indeed",
    "exactly", "precisely", "aye", "yess",
}
_YES_PHRASES = (
    "go ahead", "go for it", "do it", "please do", "sounds good", "of course", "all right",
    "that is it", "that is the one", "that is right", "that is correct", "you got it",
    "uh huh", "mhm", "mm hmm", "no problem", "why not", "not a problem", "right on",
    "yes please", "by all means", "that one is fine", "you bet",
)
_WHOLE_YES = {"i do", "it is", "that is", "it does", "do", "i would", "yes it is", "it is that"}
_WEAK_YES = {"right", "great", "fine", "perfect", "good", "please", "thanks", "thank", "cool",
             "lovely", "brilliant", "excellent", "agreed", "bingo"}
_STRONG_NO = {"no", "nope", "nah", "negative", "wrong", "incorrect", "nay", "noo", "nooo"}
_NO_PHRASES = ("not", "do not", "uh uh", "no way", "no thanks", "i do not think so",
               "not really", "rather not", "mistake", "that is not")
_ORDINALS = {"first": 0, "second": 1, "third": 2, "fourth": 3, "last": -1, "former": 0,
             "latter": -1, "1st": 0, "2nd": 1, "3rd": 2}

#: Words a bare noun phrase may carry besides the object ("uh, the red one please").
_BARE_NP_WORDS = (
    _DETERMINERS | _GENERIC_NOUNS | _STRONG_YES | _STRONG_NO | _ADJECTIVES
    | {"please", "robot", "thanks", "thank", "you", "instead", "then", "not", "mean", "meant",
       "i", "of", "course", "for", "me", "here", "there", "over", "now", "and", "go", "with"}
)

_CONTRACTIONS = (
    (r"\bcan'?t\b", "can not"), (r"\bwon'?t\b", "will not"), (r"\bain'?t\b", "is not"),
    (r"\bshan'?t\b", "shall not"), (r"n't\b", " not"), (r"\bi'm\b", "i am"),
    (r"'re\b", " are"), (r"'ve\b", " have"), (r"'ll\b", " will"), (r"'d\b", " would"),
    (r"\b(that|it|what|there|here|who|where|how|this|he|she)'s\b", r"\1 is"),
    (r"\blet's\b", "let us"), (r"'s\b", ""), (r"\bdont\b", "do not"), (r"\bthats\b", "that is"),
    (r"\bwhats\b", "what is"), (r"\bim\b", "i am"), (r"\bid\b", "i would"),
    (r"\bwanna\b", "want to"), (r"\bgimme\b", "give me"), (r"\bgotta\b", "got to"),
)

_WORD_TO_KIND = {w: k for k, ws in KIND_WORDS.items() for w in ws}
_WORD_TO_COLOR = {w: c for c, ws in COLOR_WORDS.items() for w in ws}
_WORD_TO_COLOR.update({c: c for c in OTHER_COLORS})
_WORD_TO_COLOR["gray"] = "grey"


@dataclass(frozen=True)
class Parse:
    """What an utterance means: intent, slots and the cues that reference resolution needs."""

    intent: str
    kind: str | None = None
    color: str | None = None
    text: str = ""  # the normalised text the rules saw
    anaphora: bool = False  # "it", "that one": refers back to the conversation
    ordinal: int | None = None  # "the first one" (0-based; -1 = last)
    other: bool = False  # "the other one"
    negated: bool = False  # "not the red one", "no, the blue one"
    affirmed: bool = False  # "yes, the red one"

    def to_dict(self) -> dict:
        return asdict(self)


def normalise(text: str) -> str:
    """Lower-case, expand contractions, drop punctuation and fillers, collapse spaces."""
    t = (text or "").lower().replace("\u2019", "'").replace("`", "'").replace("\u2018", "'")
    t = re.sub(r"[-_/]", " ", t)
    for pattern, repl in _CONTRACTIONS:
        t = re.sub(pattern, repl, t)
    t = re.sub(r"[^a-z0-9' ]+", " ", t).replace("'", " ")
    words = []
    for w in t.split():
        if re.fullmatch(r"y+e+s+", w):
            w = "yes"
        elif re.fullmatch(r"n+o+", w):
            w = "no"
        elif re.fullmatch(r"o+k+a*y*", w):
            w = "okay"
        elif w in ("uhhuh", "mhmm", "mmhmm"):
            w = "mhm"
        words.append(w)
    text_norm = " ".join(words)
    # "uh huh" / "uh uh" are answers, not fillers: protect them before dropping fillers.
    text_norm = re.sub(r"\buh huh\b", "mhm", text_norm)
    text_norm = re.sub(r"\buh uh\b", "nuhuh", text_norm)
    kept = [w for w in text_norm.split() if w not in _FILLERS]
    return " ".join(kept).replace("nuhuh", "uh uh")


def _singular(word: str) -> str:
    if word.endswith("ses") and word[:-2] in _WORD_TO_KIND:  # "glasses"
        return word[:-2]
    if word.endswith("xes") and word[:-2] in _WORD_TO_KIND:  # boxes
        return word[:-2]
    if word.endswith("s") and word[:-1] in _WORD_TO_KIND:
        return word[:-1]
    return word


def canonical_kind(word: str | None, extra: Iterable[str] = ()) -> str | None:
    """The world's kind for a word or phrase ("mugs" → cup); unknown words map to themselves
    when listed in ``extra`` (kinds the perception stage reports beyond the vocabulary)."""
    if not word:
        return None
    w = " ".join(_singular(x) for x in normalise(word).split())
    if w in _WORD_TO_KIND:
        return _WORD_TO_KIND[w]
    last = w.split()[-1] if w else ""
    if last in _WORD_TO_KIND:
        return _WORD_TO_KIND[last]
    extras = {normalise(e): normalise(e) for e in extra}
    return extras.get(w, w or None)


def canonical_color(word: str | None) -> str | None:
    """The world's colour for a word ("violet" → purple), or the word itself."""
    if not word:
        return None
    w = normalise(word)
    return _WORD_TO_COLOR.get(w, w or None)


def _has(text: str, phrase: str) -> bool:
    return re.search(rf"\b{re.escape(phrase)}\b", text) is not None


def _find_kind(tokens: list[str], extra_kinds: dict[str, str]) -> tuple[str | None, int | None]:
    """The object kind named, with its token index. Two-word names first ("soda can"); in a
    run of kind words the last is the head noun ("glass bottle"); otherwise the first run."""
    found: list[tuple[int, str]] = []
    i = 0
    while i < len(tokens):
        pair = f"{tokens[i]} {_singular(tokens[i + 1])}" if i + 1 < len(tokens) else None
        if pair and (pair in _WORD_TO_KIND or pair in extra_kinds):
            found.append((i + 1, _WORD_TO_KIND.get(pair) or extra_kinds[pair]))
            i += 2
            continue
        w = _singular(tokens[i])
        if w == "can" and not _can_is_noun(tokens, i):
            i += 1
            continue
        if w in extra_kinds:
            found.append((i, extra_kinds[w]))
        elif w in _WORD_TO_KIND:
            found.append((i, _WORD_TO_KIND[w]))
        i += 1
    if not found:
        return None, None
    idx, kind = found[0]
    for j, k in found[1:]:  # extend over an adjacent run: "tin can", "glass bottle"
        if j == idx + 1:
            idx, kind = j, k
        else:
            break
    return kind, idx


def _can_is_noun(tokens: list[str], i: int) -> bool:
    """'can' the object, not the modal verb: after a determiner or colour, or not followed by
    a subject pronoun ("can you ...")."""
    prev = tokens[i - 1] if i > 0 else None
    nxt = tokens[i + 1] if i + 1 < len(tokens) else None
    if prev in _DETERMINERS or prev in _WORD_TO_COLOR or prev in _ADJECTIVES or prev in (
        "soda", "tin", "metal", "drink", "drinks", "beer", "coke", "paint", "food"
    ):
        return True
    if prev in ("i", "you", "we", "they", "he", "she", "it", "who", "robot"):
        return False
    if nxt in _SUBJECTS_AFTER_MODAL or nxt in ("be", "have", "get", "bring", "give", "hand"):
        return False
    return i > 0


def _find_color(tokens: list[str]) -> tuple[str | None, int | None]:
    for i, w in enumerate(tokens):
        if i + 1 < len(tokens) and f"{w} {tokens[i + 1]}" in _WORD_TO_COLOR:
            return _WORD_TO_COLOR[f"{w} {tokens[i + 1]}"], i
        if w in _WORD_TO_COLOR:
            # "orange" after a determiner and at the end may be the fruit; still a colour here.
            return _WORD_TO_COLOR[w], i
    return None, None


def _unknown_noun(tokens: list[str]) -> str | None:
    """The head of the first noun phrase after a determiner when it names no known thing:
    "bring me the banana" → banana (so the reply can say it is not on the table)."""
    for i, w in enumerate(tokens):
        if w not in ("the", "a", "an", "my", "some", "that", "this"):
            continue
        head = None
        for x in tokens[i + 1:]:
            if x in _PREPOSITIONS or x in _WEAK_YES or x in _STRONG_NO:
                break
            head = x
        if head is None:
            continue
        if (head in _GENERIC_NOUNS or head in _ADJECTIVES or head in _ANAPHORA
                or head in _WORD_TO_COLOR or head in _ORDINALS or head in _DETERMINERS):
            return None
        if len(head) < 3 or head in ("me", "you", "us", "him", "her", "them", "thing"):
            return None
        return _singular(head)
    return None


def parse(text: str, kinds: Iterable[str] = ()) -> Parse:
    """Parse one utterance. ``kinds`` adds object kinds beyond the built-in vocabulary (for
    instance every kind currently on the table), so "the stapler" can be matched too."""
    t = normalise(text)
    tokens = t.split()
    if not tokens:
        return Parse("unknown", text=t)
    extra = {}
    for k in kinds:
        nk = normalise(k)
        if nk and nk not in _WORD_TO_KIND:
            extra[nk] = nk
            extra[_singular(nk)] = nk
    kind, kind_at = _find_kind(tokens, extra)
    color, color_at = _find_color(tokens)
    ordinal = next((_ORDINALS[w] for w in tokens if w in _ORDINALS), None)
    other = "other" in tokens or "another" in tokens
    generic = any(w in _GENERIC_NOUNS for w in tokens)
    anaphora = (
        any(w in ("it", "them", "same") for w in tokens)
        or _has(t, "that one") or _has(t, "this one") or (tokens[-1] in ("that", "this"))
    )
    has_verb = any(w in _REQUEST_VERBS for w in tokens) or _has(t, "can i") or _has(
        t, "may i") or _has(t, "could i") or _has(t, "pick up")
    action = any(w in _ACTION_VERBS for w in tokens) or _has(t, "can i") or _has(
        t, "may i") or _has(t, "could i")
    noun = None if kind or color else (_unknown_noun(tokens) if has_verb else None)
    said_kind, said_color = kind, color
    if (kind or color) and not has_verb:
        # Without a verb, a slot makes a request only as a bare noun phrase: "the blue one
        # please" is one, "the sky is blue" is not.
        slot_words = {w for w in tokens if w in _WORD_TO_COLOR or _singular(w) in _WORD_TO_KIND
                      or _singular(w) in extra or w in ("can", "soda", "tin")}
        if any(w not in _BARE_NP_WORDS and w not in slot_words for w in tokens):
            kind = color = None
    has_slot = kind is not None or color is not None or noun is not None
    first = tokens[0]

    negation = any(w in _STRONG_NO for w in tokens) or _has(t, "not") or _has(t, "do not")
    stopping = any(w in _STRONG_STOP for w in tokens) and not _has(t, "do not stop") and not (
        _has(t, "not stop") or _has(t, "never stop") or _has(t, "stop by")
    )
    if stopping:
        return Parse("stop", said_kind, said_color, t)
    cancelling = any(_has(t, p) for p in _CANCEL_PHRASES)
    if cancelling and not (has_slot and (_has(t, "instead") or _has(t, "nothing"))):
        return Parse("cancel", said_kind, said_color, t)
    if not has_slot and any(_has(t, p) for p in _WEAK_STOP_PHRASES):
        return Parse("stop", None, None, t)

    slot_at = min(i for i in (kind_at, color_at) if i is not None) if (kind or color) else None
    if has_slot or (ordinal is not None and not negation) or (other and not negation):
        # A negation before the object ("not the red one", "i don't want the cup") rejects
        # it; a bare "no" first ("no, the blue one") is a correction, i.e. a new request.
        neg_positions = [i for i, w in enumerate(tokens) if w == "not"]
        if neg_positions and (slot_at is None or min(neg_positions) < slot_at):
            return Parse("no", kind, color, t, anaphora, ordinal, other, negated=True)
        if kind is None and color is None and noun is None and not has_verb and ordinal is None:
            pass  # "the other one" alone falls through to the rules below
        else:
            corrected = first in _STRONG_NO
            affirmed = first in _STRONG_YES
            return Parse("request", kind or noun, color, t, anaphora and not has_slot,
                         ordinal, other, negated=corrected, affirmed=affirmed)

    if any(_has(t, p) for p in _HELP_PHRASES):
        return Parse("help", text=t)
    yes_phrase = any(_has(t, p) for p in _YES_PHRASES)
    if yes_phrase and any(_has(t, p) for p in ("no problem", "why not", "not a problem")):
        return Parse("yes", text=t)
    if negation or any(_has(t, p) for p in _NO_PHRASES):
        return Parse("no", text=t, anaphora=anaphora, other=other)
    short = len(tokens) <= 3
    if any(w in _STRONG_YES for w in tokens) or yes_phrase or (
        short and all(w in _WEAK_YES or w in ("that", "is", "very", "you", "robot", "it",
                                              "one", "this", "me", "much") for w in tokens)
        and any(w in _WEAK_YES for w in tokens)
    ):
        return Parse("yes", text=t, anaphora=anaphora)
    if any(_has(t, p) for p in _GREET_PHRASES):
        return Parse("greet", text=t)
    if any(_has(t, p) for p in _WHOLE_YES if t == p):
        return Parse("yes", text=t)
    if (action and len(tokens) <= 8) or (has_verb and (anaphora or generic or other)):
        return Parse("request", None, None, t, anaphora=anaphora, other=other, ordinal=ordinal)
    if len(tokens) <= 4 and any(_has(t, p) for p in ("that one", "this one", "same one")):
        return Parse("request", None, None, t, anaphora=True)
    return Parse("unknown", text=t)


def parse_objects(spec: str) -> list[tuple[str | None, str | None]]:
    """``"red cup, blue ball"`` → ``[("cup", "red"), ("ball", "blue")]`` (kind, colour);
    ``"-"`` or empty → no objects. Raises ValueError on an item with no kind."""
    spec = (spec or "").strip()
    if spec in ("", "-"):
        return []
    out: list[tuple[str | None, str | None]] = []
    for item in spec.split(","):
        words = normalise(item).split()
        if not words:
            raise ValueError(f"empty object in {spec!r}")
        color = None
        rest = []
        for w in words:
            if color is None and w in _WORD_TO_COLOR:
                color = _WORD_TO_COLOR[w]
            else:
                rest.append(w)
        if not rest:
            raise ValueError(f"object {item.strip()!r} names no kind (expected e.g. 'red cup')")
        out.append((canonical_kind(" ".join(rest)), color))
    return out
