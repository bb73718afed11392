"""Trees as data: the product's tree file, the registry behind it, the checker, and ``handover
tree show|check|export``; a tree exported and run again gives the same runs."""

from __future__ import annotations

import dataclasses
import inspect
import re
import subprocess
import sys
import xml.etree.ElementTree as ET

import py_trees
import pytest
from conftest import REPO, SHARED

import app.cli
from app.scenario import load_scenario
from app.scripted import run_scenario
from behaviors.registry import REGISTRY, REQUIRED, SPECS, TYPES
from hardware.profile import load_profile
from trees import PRODUCT_TREE, TreeFileError, TreeRefused, load_tree
from trees.check import check
from trees.document import SimTimeout, build, expand, parse, read, to_xml
from trees.render import show

PRODUCT = PRODUCT_TREE.read_text()


def product_with(*changes: str) -> str:
    """The product's file with each ``old`` (found once) replaced by its ``new``."""
    text = PRODUCT
    for old, new in zip(changes[::2], changes[1::2], strict=True):
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    return text


def cli(capsys, *argv: str) -> tuple[int, str, str]:
    status = app.cli.main(list(argv))
    out = capsys.readouterr()
    return status, out.out, out.err


# ---------------------------------------------------------------- the product's tree


def test_the_product_file_is_what_export_writes():
    """Round trip: the file is the canonical text of what it holds, so export → load →
    export gives the same bytes, and the TreeNodesModel is the registry's."""
    assert to_xml(parse(PRODUCT)) == PRODUCT


def test_the_product_tree_is_clean_and_runs_the_guard_first():
    assert check(read(PRODUCT_TREE)) == []
    root = load_tree()
    assert isinstance(root, py_trees.composites.Sequence) and root.memory is False
    guard, body = root.children
    assert guard.name == "Safety" and guard.memory is False
    assert [c.name for c in guard.children] == [
        "Emergency stop clear", "Contact force within limit", "Speed and separation",
        "Ask, don't freeze"]
    assert isinstance(body, py_trees.composites.Selector) and body.memory is True


def test_the_product_file_passes_tree_check(capsys):
    """``handover tree check trees/handover.xml``: exit 0, the ExecuteGrasp subtree with it
    (every key its steps read is written before, access as declared)."""
    assert cli(capsys, "tree", "check", str(PRODUCT_TREE)) == (0, f"{PRODUCT_TREE}: ok\n", "")
    names = [n.label for n, _ in expand(read(PRODUCT_TREE)).walk()]
    assert names.count("Check the plan") == 2 and "Execute grasp again" in names


def test_named_targets_and_texts_are_data():
    """What were closures in the Python builder are named options with parameters."""
    nodes = {n.label: n for n, _ in expand(read(PRODUCT_TREE)).walk()}
    assert nodes["Lift"].ports == {"target": "above_grasp", "dz": 0.1, "tolerance_m": 0.015}
    assert nodes["Set down"].ports["touch_n"] == 3.0
    assert nodes["Carry to the person"].ports["pose"] == "/handover/pose"
    assert nodes["Retreat home"].ports == {"target": "home"}
    assert nodes["Report"].ports == {"compose": "report"}
    assert nodes["Explain"].ports == {"compose": "explanation"}
    built = {b.name: b for b in load_tree().iterate()}
    assert built["Retreat home"].joints and not built["Lift"].joints
    assert built["Carry to the person"].speed == 0.5


def test_readme_tree_is_handover_tree_show():
    section = (REPO / "README.md").read_text().split("\n## The tree\n", 1)[1].split("\n## ")[0]
    block = re.search(r"^```text\n(.*?)^```$", section, re.MULTILINE | re.DOTALL)[1]
    assert block == show(read(PRODUCT_TREE))


# ---------------------------------------------------------------- the registry


@pytest.mark.parametrize("spec", SPECS, ids=[s.id for s in SPECS])
def test_every_port_is_typed_with_the_constructors_default(spec):
    signature = inspect.signature(spec.cls.__init__).parameters
    for p in spec.params:
        assert p.type in (*TYPES, "key"), p
        assert p.type != "key" or p.value_type, p
        assert p.keyword in signature, f"{spec.id}.{p.name}: no argument {p.keyword}"
        default = signature[p.keyword].default
        expected = REQUIRED if default is inspect.Parameter.empty else default
        assert p.default == expected, f"{spec.id}.{p.name}: {p.default!r} != {expected!r}"
        if p.default not in (None, REQUIRED):
            assert p.parse(p.format(p.default)) == p.default
    names = [p.name for p in spec.params] + [k.name for k in spec.keys]
    assert len(names) == len(set(names)), names


# ---------------------------------------------------------------- the checker


def test_a_read_without_a_writer_names_the_key_and_the_reader(tmp_path, capsys):
    path = tmp_path / "no_commit.xml"
    path.write_text(product_with('<CommitTarget name="Commit target" />\n', ""))
    status, out, err = cli(capsys, "tree", "check", str(path))
    assert status == 1 and err == ""
    first = out.splitlines()[0]
    assert first.startswith(f"{path}: Pick and hand over > ") and "Plan grasp: " in first
    assert "reads /task/target, which nothing writes before it" in first
    with pytest.raises(TreeRefused, match="/task/target"):
        load_tree(path)


ROOT_END = '    </ReactiveSequence>\n  </BehaviorTree>\n  <BehaviorTree ID="Safety">'


@pytest.mark.parametrize("changes, rule, says", [
    (('<Clarify name="Clarify" />', '<Clarify name="Understand" />'), "names",
     "2 children are named 'Understand'"),
    (('<Sequence name="Carry">', '<Sequence name="Carry" memory="false">'), "memory",
     'a Sequence with memory="false"'),
    (('<MoveArm name="Retreat home" target="home" />', '<MoveArm name="Retreat home" />'),
     "ports", "MoveArm needs port target"),
    (('<ReactiveSequence name="Pick and hand over">', '<Sequence name="Pick and hand over">',
      ROOT_END, ROOT_END.replace("ReactiveSequence", "Sequence", 1)),
     "guard", "the root is a Sequence"),
    (('<SpeedAndSeparation name="Speed and separation" />', ""), "guard",
     "ReactiveSequence of EmergencyStop, ContactForceLimit, SpeedAndSeparation, MakeWay"),
], ids=["names", "memory", "ports", "guard-root", "guard-leaves"])
def test_each_rule_finds_what_it_is_for(changes, rule, says):
    findings = check(parse(product_with(*changes)))
    assert [f.rule for f in findings] == [rule], findings
    assert says in str(findings[0])


def test_the_guard_must_come_before_the_task():
    moved = product_with('      <SubTree ID="Safety" _autoremap="true" />\n', "",
                         ROOT_END, '      <SubTree ID="Safety" />\n' + ROOT_END)
    (finding,) = check(parse(moved))
    assert finding.rule == "guard" and "it is a Fallback 'Task or explain'" in str(finding)


def test_declared_ports_must_match_the_blackboard_client(monkeypatch):
    spec = REGISTRY["CommitTarget"]
    assert spec.keys[0].key == "/dialogue/target"
    monkeypatch.setitem(REGISTRY, "CommitTarget", dataclasses.replace(spec, keys=spec.keys[1:]))
    findings = [str(f) for f in check(read(PRODUCT_TREE)) if f.rule == "access"]
    assert findings == [("Pick and hand over > Task or explain > Task > Commit target: "
                         "CommitTarget registers /dialogue/target on its blackboard client, "
                         "but declares no port for it")]


def test_checking_leaves_no_blackboard_clients_behind():
    before = set(py_trees.blackboard.Blackboard.clients)
    check(read(PRODUCT_TREE))
    assert set(py_trees.blackboard.Blackboard.clients) == before


# ---------------------------------------------------------------- bad files


@pytest.mark.parametrize("text, says", [
    ("<root BTCPP_format='4'><BehaviorTree ID='A'>", "invalid XML: "),
    ('<root><BehaviorTree ID="A"><AlwaysSuccess/></BehaviorTree></root>', 'BTCPP_format="4"'),
    (PRODUCT.replace("<OpenGripper ", "<OpenHand "),
     "unknown node ID 'OpenHand'; known: Sequence, ReactiveSequence, "),
    (PRODUCT.replace('dz="0.015"', 'dz="low"'), "port dz: expected a number, got 'low'"),
    (PRODUCT.replace('target="home"', 'target="garage"', 1),
     ("port target: expected one of above_grasp, stored, home, rise, transit, pregrasp, grasp, "
      "backoff, withdraw, lift_clear, carry_height, over_spot, got 'garage'")),
    (PRODUCT.replace('<HandOver name="Hand over there" />',
                     '<HandOver name="Hand over there" colour="red" />'),
     "port colour: unknown port; HandOver's ports: take_timeout_s, re_present, result, outcome"),
    (PRODUCT.replace('<PlanGrasp name="Plan grasp" />',
                     '<PlanGrasp name="Plan grasp" target="{/task/other}" />'),
     "port target: the behaviour always uses {/task/target}"),
    (PRODUCT.replace('<SubTree ID="Grasp"', '<SubTree ID="Grab"'),
     "SubTree 'Grab' is not a BehaviorTree"),
    (PRODUCT.replace('target="stored" pose="{/handover/pose}"', 'target="stored"'),
     "pose_key goes with target 'stored'"),
], ids=["xml", "format", "node-id", "number", "choice", "port", "fixed-key", "subtree",
        "combination"])
def test_a_bad_file_is_one_line_and_exit_2(text, says, tmp_path, capsys):
    path = tmp_path / "bad.xml"
    path.write_text(text)
    status, out, err = cli(capsys, "tree", "check", str(path))
    assert status == 2 and out == ""
    assert err.startswith(f"handover tree check: {path}: ") and says in err, err
    assert err.count("\n") == 1
    with pytest.raises(TreeFileError, match=re.escape(says)):
        load_tree(path)


def test_show_and_export_of_a_bad_file_exit_2(tmp_path, capsys):
    path = tmp_path / "bad.xml"
    path.write_text(PRODUCT.replace("<OpenGripper ", "<OpenHand "))
    for command in ("show", "export"):
        status, out, err = cli(capsys, "tree", command, str(path))
        assert (status, out) == (2, "") and err.startswith(f"handover tree {command}: {path}: ")


def test_run_and_console_refuse_a_bad_tree_before_starting(tmp_path, capsys):
    path = tmp_path / "no_commit.xml"
    path.write_text(product_with('<CommitTarget name="Commit target" />\n', ""))
    scenario = str(SHARED / "scenarios" / "estop.yaml")
    for argv in (["run", "--scenario", scenario], ["console"]):
        status, out, err = cli(capsys, *argv, "--tree", str(path))
        assert status == 2 and out == ""
        assert err.startswith(f"handover {argv[0]}: {path}: tree refused: ")
        assert "/task/target" in err and err.count("\n") == 1
    status, _, err = cli(capsys, "run", "--scenario", scenario, "--tree", str(tmp_path / "x.xml"))
    assert status == 2 and "x.xml: cannot read" in err


def test_console_tree_flag_gives_every_session_that_tree(tmp_path, monkeypatch):
    """``handover console --tree FILE``: the sessions it makes (one per profile) build their
    runs from the file."""
    import app.console.app

    path = tmp_path / "renamed.xml"
    path.write_text(product_with('<Perceive name="Perceive the table" />',
                                 '<Perceive name="Look at the table" />'))
    made = {}
    monkeypatch.setattr(app.console.app.HandoverConsole, "run",
                        lambda console: made.update(factory=console.driver.make_session))
    assert app.cli.main(["console", "--tree", str(path), "--record-dir", str(tmp_path)]) == 0
    session = made["factory"](load_profile("sim"), None)
    assert session.tree_file == path
    session.open()
    try:
        assert "Look at the table" in {b.name for b in session.runner.root.iterate()}
    finally:
        session.close()


# ---------------------------------------------------------------- show and export


def test_show_draws_names_types_memory_and_ports(capsys):
    status, out, _ = cli(capsys, "tree", "show")
    assert status == 0
    lines = out.splitlines()
    assert re.fullmatch(r"Pick and hand over +ReactiveSequence \(memory=False\)", lines[0])
    assert any(re.fullmatch(r"    │   │   ├── Lift +MoveArm target=above_grasp dz=0.1 "
                            r"tolerance_m=0.015", line) for line in lines)
    assert any("Dialogue" in line and "[SubTree Dialogue]" in line for line in lines)


def test_export_round_trips_exactly(tmp_path, capsys):
    first, second = tmp_path / "a.xml", tmp_path / "b.xml"
    assert cli(capsys, "tree", "export", "--out", str(first))[0] == 0
    assert cli(capsys, "tree", "export", str(first), "--out", str(second))[0] == 0
    assert first.read_text() == second.read_text() == PRODUCT
    assert cli(capsys, "tree", "export")[1] == PRODUCT


def test_export_dot_and_svg(capsys):
    names = {n.label for n, _ in expand(read(PRODUCT_TREE)).walk()}
    status, dot, _ = cli(capsys, "tree", "export", "--format", "dot")
    assert status == 0 and dot.startswith("digraph ")
    assert all(f'"{name}"' in dot or f"{name} [" in dot for name in names)
    status, svg, _ = cli(capsys, "tree", "export", "--format", "svg")
    texts = {t.text for t in ET.fromstring(svg).iter("{http://www.w3.org/2000/svg}text")}
    assert status == 0 and names <= texts


def test_bt_cpp_decorators_and_parallel_map_onto_py_trees():
    doc = parse("""<root BTCPP_format="4"><BehaviorTree ID="T">
      <Parallel name="Both" success_count="-1">
        <RetryUntilSuccessful name="Thrice" num_attempts="3"><AlwaysFailure name="F"/>
        </RetryUntilSuccessful>
        <Timeout name="Quick" msec="1500"><Inverter name="Not"><AlwaysSuccess name="S"/>
        </Inverter></Timeout>
        <ForceSuccess name="Anyway"><Action ID="OpenGripper" name="Open"/></ForceSuccess>
      </Parallel></BehaviorTree></root>""")
    root = build(expand(doc))
    retry, timeout, force = root.children
    assert isinstance(root.policy, py_trees.common.ParallelPolicy.SuccessOnAll)
    assert isinstance(retry, py_trees.decorators.Retry) and retry.num_failures == 3
    assert isinstance(timeout, py_trees.decorators.Timeout) and timeout.duration == 1.5
    assert isinstance(timeout.decorated, py_trees.decorators.Inverter)
    assert isinstance(force, py_trees.decorators.FailureIsSuccess)
    assert isinstance(timeout, SimTimeout)
    assert to_xml(parse(to_xml(doc))) == to_xml(doc)


class Told(py_trees.behaviour.Behaviour):
    """Runs until stopped; remembers being told of a timeout."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.told: list[float] = []

    def update(self):
        return py_trees.common.Status.RUNNING

    def on_timeout(self, after_s: float) -> None:
        self.told.append(after_s)


def test_timeout_runs_on_the_hal_clock(monkeypatch):
    """``<Timeout msec>`` fires when the HAL's clock (sim time) passes the limit, never on wall
    time, and tells the running behaviour why it is stopped; without a HAL, wall time. The
    retry counts its attempts in words."""
    import trees.document

    class Hal:
        t = 100.0

        def now(self) -> float:
            return self.t

    hal, wall = Hal(), [0.0]
    monkeypatch.setattr(trees.document.time, "monotonic", lambda: wall[0])
    leaf = Told("Work")
    timeout = SimTimeout("Work within 1.5 s", leaf, 1.5)
    py_trees.trees.setup(timeout, hal=hal)
    Status = py_trees.common.Status
    timeout.tick_once()
    wall[0] = 1e6  # an age of wall time: nothing happens
    hal.t = 101.4
    timeout.tick_once()
    assert timeout.status == Status.RUNNING and leaf.told == []
    assert timeout.feedback_message == "0.1 s left"
    hal.t = 101.6
    timeout.tick_once()
    assert timeout.status == Status.FAILURE and leaf.status == Status.INVALID
    assert leaf.told == [pytest.approx(1.6)] and timeout.feedback_message == "timed out after 2 s"
    retry = build(expand(parse("""<root BTCPP_format="4"><BehaviorTree ID="T">
      <RetryUntilSuccessful name="Twice" num_attempts="2"><AlwaysFailure name="F"/>
      </RetryUntilSuccessful></BehaviorTree></root>""")))
    retry.tick_once()
    assert (retry.status, retry.feedback_message) == (Status.RUNNING,
                                                      "attempt 1 of 2 failed: trying again")
    retry.tick_once()
    assert (retry.status, retry.feedback_message) == (Status.FAILURE, "all 2 attempts failed")
    bare = SimTimeout("No HAL", Told("Work"), 1.5)
    py_trees.trees.setup(bare)
    wall[0] = 0.0
    bare.tick_once()
    wall[0] = 2.0
    bare.tick_once()
    assert bare.status == Status.FAILURE


# ---------------------------------------------------------------- an exported tree runs the same


# (The product tree is its XML file, which export writes back exactly, so a delivery run
# here would repeat the acceptance scenario's; the short scenarios check the --tree path.)
@pytest.mark.parametrize("name", ["declined", "estop"])
def test_the_exported_tree_runs_the_same(name, tmp_path, capsys):
    exported = tmp_path / "exported.xml"
    assert cli(capsys, "tree", "export", "--out", str(exported))[0] == 0
    scenario = load_scenario(SHARED / "scenarios" / f"{name}.yaml")
    product = run_scenario(scenario, load_profile("sim"), record_dir=tmp_path / "a")
    again = run_scenario(scenario, load_profile("sim"), record_dir=tmp_path / "b", tree=exported)
    keep = ("outcome", "passed", "object", "sim_time_s", "ticks", "grasp_attempts")
    assert {k: again[k] for k in keep} == {k: product[k] for k in keep}
    assert again["passed"]


def test_handover_run_tree_flag(tmp_path):
    exported = tmp_path / "exported.xml"
    exported.write_text(PRODUCT)
    done = subprocess.run([sys.executable, "-m", "app", "run", "--profile", "sim", "--scenario",
                           str(SHARED / "scenarios" / "estop.yaml"), "--tree", str(exported),
                           "--record-dir", str(tmp_path)], capture_output=True, text=True,
                          timeout=300, cwd=REPO, check=False)
    assert done.returncode == 0, done.stderr
    assert "outcome: aborted (as expected)" in done.stdout
