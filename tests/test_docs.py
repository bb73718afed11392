"""The documentation shows what the code does: every scenario example in docs/scenario.md
validates, every command in docs/cli.md and the README parses and names only flags it has, the
shell sessions print what they show, the JSON examples have the keys the code writes, and the
README's demo block is what ``handover run`` prints."""

from __future__ import annotations

import json
import re
import shlex

import pytest
import yaml
from conftest import REPO

import app.cli
from app.bench import Result
from app.record import read_record
from app.scenario import load_scenario, parse_scenario
from app.scripted import step_lines
from hardware.config import ConfigError

README = REPO / "README.md"
SCENARIO_MD = REPO / "docs" / "scenario.md"
CLI_MD = REPO / "docs" / "cli.md"
RECORD = REPO / "tests" / "snapshots" / "replay_delivered.jsonl"  # a run of delivered_red_cup
FENCE = re.compile(r"^```(\w*)[ \t]*([^\n]*)\n(.*?)^```[ \t]*$", re.MULTILINE | re.DOTALL)

HEADER = re.compile(r"== (?P<name>.+) \((?P<path>\S+\.yaml)\)")
STEP = re.compile(r"[ \d]{3}\d\.\d\d s  (?:ok  |FAIL) (?P<name>.+?): .+")  # {t:7.2f}
OUTCOME = re.compile(r"outcome: (?P<outcome>\w+) \((as expected|expected \w+)\); \d+\.\d s sim in "
                     r"\d+\.\d s; record runs/\S+-seed\d+\.jsonl")


def fenced(text: str, lang: str) -> list[tuple[str, str, int]]:
    """The ``lang`` code blocks of Markdown text: (the tag after the language, e.g. "fragment"
    in ```yaml fragment, the block's text, where it starts)."""
    return [(m[2].strip(), m[3], m.start()) for m in FENCE.finditer(text) if m[1] == lang]


def ids(blocks) -> list[str]:
    return [f"{tag or 'plain'}@{start}" for tag, _, start in blocks]


# ---------------------------------------------------------------- docs/scenario.md

YAML_BLOCKS = fenced(SCENARIO_MD.read_text(), "yaml")


def test_scenario_doc_has_a_whole_example():
    assert [tag for tag, _, _ in YAML_BLOCKS].count("") >= 1


@pytest.mark.parametrize("tag, text, start", YAML_BLOCKS, ids=ids(YAML_BLOCKS))
def test_every_scenario_example_is_what_the_loader_says(tag, text, start):
    """A plain block is a whole scenario; a fragment is keys to put into the first whole one;
    a bad example is refused with the message quoted in the paragraph before it."""
    data = yaml.safe_load(text)
    if tag == "":
        parse_scenario(data, SCENARIO_MD)
    elif tag == "fragment":
        whole = next(yaml.safe_load(t) for g, t, _ in YAML_BLOCKS if g == "")
        parse_scenario({**whole, **data}, SCENARIO_MD)
    elif tag == "invalid":
        with pytest.raises(ConfigError) as err:
            parse_scenario(data, SCENARIO_MD)
        before = SCENARIO_MD.read_text()[:start].rstrip().rsplit("\n\n", 1)[-1]
        quoted = re.findall(r"`([^`]+)`", before.replace("\n", " "))
        assert quoted and all(q in str(err.value) for q in quoted), str(err.value)
    else:
        pytest.fail(f"```yaml {tag}: use no tag, 'fragment' or 'invalid'")


# ---------------------------------------------------------------- docs/cli.md

COMMANDS = [line for _, text, _ in fenced(CLI_MD.read_text(), "sh")
            for line in text.splitlines() if line.startswith("handover ")]
SYNOPSES = [(path.name, s) for path in (CLI_MD, README)
            for s in re.findall(r"^\| `(handover [^`]+)`", path.read_text(), re.MULTILINE)]
SESSIONS = [chunk.partition("\n")[::2] for _, text, _ in fenced(CLI_MD.read_text(), "console")
            for chunk in re.split(r"^\$ ", text, flags=re.MULTILINE)[1:]]
JSON_BLOCKS = fenced(CLI_MD.read_text(), "json")


def test_cli_doc_has_examples_of_each_kind():
    assert COMMANDS and SYNOPSES and SESSIONS and JSON_BLOCKS


@pytest.mark.parametrize("line", COMMANDS)
def test_every_command_example_parses(line):
    args = app.cli.build_parser().parse_args(shlex.split(line)[1:])
    assert callable(args.func)


@pytest.mark.parametrize("doc, synopsis", SYNOPSES, ids=[f"{d}: {s}" for d, s in SYNOPSES])
def test_every_synopsis_names_a_command_and_only_its_flags(doc, synopsis, capsys):
    """``handover hw check [--profile P] [--json]``: ``handover hw check --help`` lists both."""
    command = re.match(r"handover((?: [a-z]+)+)", synopsis)[1].split()  # e.g. hw check
    with pytest.raises(SystemExit):
        app.cli.build_parser().parse_args([*command, "--help"])
    help_text = capsys.readouterr().out
    assert help_text.startswith(f"usage: handover {' '.join(command)} ")
    for flag in re.findall(r"--[a-z][a-z-]*", synopsis):
        assert flag in help_text, f"{' '.join(command)} has no {flag}"


@pytest.mark.parametrize("command, shown", SESSIONS, ids=[c for c, _ in SESSIONS])
def test_shell_sessions_print_what_they_show(command, shown, capsys, monkeypatch):
    """Run in this process: sessions hold only quick commands (parse, bad input)."""
    monkeypatch.chdir(REPO)
    argv = shlex.split(command)
    assert argv[0] == "handover"
    status = app.cli.main(argv[1:])
    out = capsys.readouterr()
    assert out.out + out.err == shown
    assert status == (2 if out.err else 0)


@pytest.mark.parametrize("tag, text, start", JSON_BLOCKS, ids=ids(JSON_BLOCKS))
def test_json_examples_have_the_keys_the_code_writes(tag, text, start, capsys):
    example = json.loads(text)
    if tag == "run":  # the summary line, which a run record ends with
        *_, outcome = read_record(RECORD)
        assert set(example) == set(outcome) - {"type", "t", "event"}
    elif tag == "bench":
        result = Result("sim", {"rtf": 31.2})
        result.goal("rtf", ">=", 20)
        written = result.as_dict()
        assert set(example) == set(written)
        assert set(example["goals"][0]) == set(written["goals"][0])
    elif tag == "profiles":
        assert app.cli.main(["profiles", "--json"]) == 0
        rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
        assert set(example) == set(next(r for r in rows if r["profile"] == example["profile"]))
    else:
        assert tag == "", f"```json {tag}: no check for this tag"


# ---------------------------------------------------------------- the README's demo


def readme_demo() -> list[str]:
    """The lines of the output block in the README's quick start."""
    quick = README.read_text().split("## Quick start", 1)[1].split("\n## ", 1)[0]
    (block,) = [text for _, text, _ in fenced(quick, "text")]
    return block.splitlines()


def test_readme_demo_has_the_form_handover_run_prints():
    header, *steps, outcome = readme_demo()
    head = HEADER.fullmatch(header)
    assert head and head["path"] == "scenarios/delivered_red_cup.yaml"
    assert head["name"] == load_scenario(REPO / head["path"]).name
    assert steps and [line for line in steps if not STEP.fullmatch(line)] == []
    end = OUTCOME.fullmatch(outcome)
    assert end and end["outcome"] == "delivered", outcome


def test_readme_demo_steps_are_those_of_a_run():
    """The same steps in the same order as in a run record of that scenario (the console's
    replay snapshot), printed the way ``handover run`` prints them, and all in today's tree."""
    from trees.handover import create_pick_and_handover_tree

    lines = list(read_record(RECORD))
    assert lines[0]["scenario"].endswith("delivered_red_cup.yaml")
    last: dict[str, str] = {}
    ran = [step for line in lines if line["type"] == "tick"
           for step in step_lines(line["t"], line["tree"], last)]
    names = [STEP.fullmatch(step)["name"] for step in ran]
    assert [STEP.fullmatch(step)["name"] for step in readme_demo()[1:-1]] == names
    assert set(names) <= {b.name for b in create_pick_and_handover_tree().iterate()}
