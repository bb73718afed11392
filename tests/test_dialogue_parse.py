"""Parser and reference-resolution cases: the shared dev file, our unseen-phrasing file, and
context across turns."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest

from behaviors.dialogue.resolve import (
    AMBIGUOUS,
    NOT_FOUND,
    RESOLVED,
    DialogueContext,
    resolve,
)
from language.parse import normalise, parse, parse_objects

DATA = Path(__file__).parent / "data"
SHARED_DEV = Path(__file__).parents[1] / "../shared/data/utterances-dev.tsv"
DEV = DATA / "utterances-dev.tsv" if (DATA / "utterances-dev.tsv").is_file() else SHARED_DEV


@dataclass(frozen=True)
class Obj:
    kind: str | None
    color: str | None


COLUMNS = 7  # text, objects, intent, kind, color, target, clarify


def _cases(path: Path) -> list[tuple]:
    """The rows of a cases file; a row without its seven columns is an error, not a skip."""
    rows = []
    for number, line in enumerate(path.read_text().splitlines(), 1):
        if line.startswith("#") or not line.strip():
            continue
        fields = line.split("\t")
        if len(fields) != COLUMNS:
            raise ValueError(f"{path.name}:{number}: {len(fields)} tab-separated columns, "
                             f"not {COLUMNS}: {line!r}")
        rows.append(tuple(fields))
    return rows


def test_a_malformed_cases_row_is_an_error(tmp_path) -> None:
    bad = tmp_path / "cases.tsv"
    bad.write_text("# text\tobjects\n\nthe red cup\tcup:red\tbring\tcup\tred\t0\n")
    with pytest.raises(ValueError, match=r"cases.tsv:3: 6 tab-separated columns, not 7"):
        _cases(bad)


def _check(text, objs, intent, kind, color, target, clarify) -> None:
    objects = [Obj(k, c) for k, c in parse_objects(objs)]
    p = parse(text, kinds=[o.kind for o in objects])
    res = resolve(p, objects)
    got = (p.intent, p.kind, p.color, res.target, res.clarify is not None)
    want = (intent, None if kind == "-" else kind, None if color == "-" else color,
            None if target == "-" else int(target), clarify == "yes")
    assert got == want, f"{text!r}: {got} != {want} (clarify: {res.clarify})"


@pytest.mark.parametrize("row", _cases(DEV), ids=lambda r: r[0] or "<empty>")
def test_dev_file(row) -> None:
    _check(*row)


@pytest.mark.parametrize("row", _cases(DATA / "utterances-extra.tsv"),
                         ids=lambda r: r[0].strip() or "<blank>")
def test_extra_file(row) -> None:
    _check(*row)


def test_extra_file_is_large_and_covers_every_intent() -> None:
    rows = _cases(DATA / "utterances-extra.tsv")
    assert len(rows) >= 150
    assert {r[2] for r in rows} == {"request", "yes", "no", "stop", "cancel", "greet", "help",
                                    "unknown"}


def test_dev_copy_matches_shared_when_present() -> None:
    if not SHARED_DEV.is_file():
        pytest.skip("shared/ not beside the repository")
    assert (DATA / "utterances-dev.tsv").read_text() == SHARED_DEV.read_text()


@pytest.mark.parametrize("text,expected", [
    ("  Bring ME   the RED cup!!  ", "bring me the red cup"),
    ("I'd like the cup", "i would like the cup"),
    ("um, uh, the cup", "the cup"),
    ("that's right", "that is right"),
])
def test_normalise(text, expected) -> None:
    assert normalise(text) == expected


@pytest.mark.parametrize("text,kind", [
    ("the mugs", "cup"), ("a cube", "box"), ("the tin", "can"), ("the soda can", "can"),
    ("a sphere", "ball"), ("the flask", "bottle"),
])
def test_kind_synonyms(text, kind) -> None:
    assert parse(f"bring me {text}").kind == kind


def test_modal_can_is_not_an_object() -> None:
    assert parse("can you give me the box").kind == "box"
    assert parse("can you give me the can").kind == "can"
    assert parse("can i have it").kind is None


def test_unknown_object_word_is_kept_so_the_reply_can_say_it_is_missing() -> None:
    p = parse("bring me the banana")
    assert (p.intent, p.kind) == ("request", "banana")
    res = resolve(p, [Obj("cup", "red")])
    assert res.status == NOT_FOUND and "banana" in res.reply and "red cup" in res.reply


def test_extra_kinds_from_the_table() -> None:
    p = parse("pass me the stapler", kinds=["stapler"])
    assert p.kind == "stapler"
    assert resolve(p, [Obj("cup", "red"), Obj("stapler", None)]).target == 1


def test_clarification_names_the_candidates_and_the_answer_resolves_it() -> None:
    table = [Obj("cup", "red"), Obj("cup", "blue"), Obj("ball", "green")]
    ctx = DialogueContext()
    first = resolve(parse("bring me the cup"), table, ctx)
    assert first.status == AMBIGUOUS
    assert first.reply == "Which cup, the red one or the blue one?"
    ctx.remember(first)
    answer = resolve(parse("the blue one"), table, ctx)
    assert (answer.status, answer.target) == (RESOLVED, 1)


def test_same_colour_different_kinds_question() -> None:
    res = resolve(parse("the red one"), [Obj("cup", "red"), Obj("ball", "red")])
    assert res.reply == "Which red one, the cup or the ball?"


def test_ordinal_answer_picks_from_the_question() -> None:
    table = [Obj("cup", "red"), Obj("cup", "blue")]
    ctx = DialogueContext()
    ctx.remember(resolve(parse("give me a cup"), table, ctx))
    assert resolve(parse("the second one"), table, ctx).target == 1


def test_that_one_and_it_refer_back() -> None:
    table = [Obj("cup", "red"), Obj("ball", "blue")]
    ctx = DialogueContext()
    ctx.remember(resolve(parse("the blue ball"), table, ctx))
    assert resolve(parse("bring it to me"), table, ctx).target == 1
    assert resolve(parse("give me that one"), table, ctx).target == 1


def test_answer_naming_something_absent_asks_again() -> None:
    table = [Obj("cup", "red"), Obj("cup", "blue")]
    ctx = DialogueContext()
    ctx.remember(resolve(parse("bring me the cup"), table, ctx))
    again = resolve(parse("the green one"), table, ctx)
    assert again.status == AMBIGUOUS
    assert again.reply.startswith("I can't see a green cup.")


def test_not_found_reply_lists_the_table() -> None:
    res = resolve(parse("please give me the orange can"), [Obj("ball", "red"),
                                                          Obj("box", "green")])
    assert res.status == NOT_FOUND
    assert res.reply == "I can't see an orange can. I can see a red ball and a green box."


def test_empty_table() -> None:
    res = resolve(parse("bring me the cup"), [])
    assert res.status == NOT_FOUND and "nothing" in res.reply


def test_objects_argument() -> None:
    assert parse_objects("red cup, Blue Mug ,green cube") == [
        ("cup", "red"), ("cup", "blue"), ("box", "green")]
    assert parse_objects("-") == []
    with pytest.raises(ValueError):
        parse_objects("red")
