"""Tree files: BehaviorTree.CPP v4 XML read into a document, written back, and built into a
py_trees tree.

The file is ``<root BTCPP_format="4" main_tree_to_execute="ID">`` with one ``<BehaviorTree
ID="...">`` per tree and a ``<TreeNodesModel>`` describing our nodes' ports (written from
``behaviors.registry``; ignored on reading). Nodes map onto py_trees so that each XML form
means one py_trees form:

- ``Sequence`` / ``Fallback``: py_trees ``Sequence`` / ``Selector`` with ``memory=True`` (a
  running child is resumed, BT.CPP's and py_trees' semantics alike); ``ReactiveSequence`` /
  ``ReactiveFallback``: ``memory=False`` (every tick starts again from the first child).
- ``Parallel success_count="-1"`` (all) or ``"1"`` with ``failure_count="1"``: py_trees
  ``Parallel`` with ``SuccessOnAll`` / ``SuccessOnOne``.
- Decorators: ``RetryUntilSuccessful num_attempts`` (py_trees' ``Retry``, its feedback in
  words), ``Timeout msec`` (``SimTimeout``: py_trees' ``Timeout`` on the HAL's clock, so that
  it fires at the same sim time in every lockstep run), ``Inverter``, ``ForceSuccess``
  (``FailureIsSuccess``), ``ForceFailure`` (``SuccessIsFailure``),
  ``KeepRunningUntilFailure`` (``SuccessIsRunning``), ``Repeat num_cycles``. Leaves:
  ``AlwaysSuccess``, ``AlwaysFailure`` and the registry's behaviours, by ID, ports as
  attributes.
- ``<SubTree ID="..." name="..."/>``: the named tree in place (renamed if ``name`` is given).
  py_trees has one blackboard, so subtrees share it: ``_autoremap="true"``, no port remapping.

The compact form (``<MoveArm .../>``) and the explicit one (``<Action ID="MoveArm" .../>``)
are both read; the compact one is written.
"""

from __future__ import annotations

import dataclasses
import time
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import py_trees

from behaviors.registry import REGISTRY, REQUIRED, SPECS, TYPES, Param, PortError, parse_key


class TreeFileError(ValueError):
    """A file that is no tree: invalid XML, an unknown node ID, a bad port value (one line)."""


@dataclass
class Node:
    tag: str  # the node's ID: Sequence, MoveArm, SubTree, ...
    name: str | None = None  # as written (None: BT.CPP's default, the ID)
    ports: dict[str, Any] = field(default_factory=dict)  # the ports written, typed
    children: list[Node] = field(default_factory=list)
    subtree: str | None = None  # a SubTree's ID; in an expanded tree, the subtree it roots
    extra: dict[str, str] = field(default_factory=dict)  # a composite's stray attributes

    @property
    def label(self) -> str:
        return self.name or self.tag

    def walk(self, path: tuple[str, ...] = ()) -> Iterator[tuple[Node, tuple[str, ...]]]:
        """Every node in tick order (depth first), with the names from the root to it."""
        path = (*path, self.label)
        yield self, path
        for child in self.children:
            yield from child.walk(path)


@dataclass
class Document:
    trees: dict[str, Node]  # BehaviorTree ID: its root, in file order
    main: str


# ---------------------------------------------------------------- BT.CPP's own nodes


class SimTimeout(py_trees.decorators.Timeout):
    """py_trees' ``Timeout`` on the HAL's clock (``setup(hal=...)``: ``hal.now()``, sim time
    with a simulated world), so that a lockstep run times out at the same tick whatever the
    CPU; ``time.monotonic`` without a HAL. Before it stops its child it tells each behaviour
    running under it that has an ``on_timeout(after_s)`` method (a step that reports why it
    ended, such as a grasp stage); its feedback says after how long it fired. Time during which
    the safety guard holds the arm for the person does not count (``/safety/status.held_s``).
    """

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour,
                 duration: float = 5.0) -> None:
        super().__init__(name, child, duration)
        self.clock: Callable[[], float] = time.monotonic
        self.started = 0.0

    def setup(self, **kwargs: Any) -> None:
        hal = kwargs.get("hal")
        self.clock = hal.now if hal is not None else time.monotonic

    def initialise(self) -> None:
        self.started = self.clock()
        self.finish_time = self.started + self.duration
        self.held_s = self._held_s()
        self.feedback_message = ""

    @staticmethod
    def _held_s() -> float:
        """How long the safety guard has held the arm for the person (``MakeWay``), 0 when
        it does not."""
        status = py_trees.blackboard.Blackboard.storage.get("/safety/status")
        return getattr(status, "held_s", 0.0)

    def update(self) -> py_trees.common.Status:
        now = self.clock()
        running = self.decorated.status == py_trees.common.Status.RUNNING
        held_s = self._held_s()
        if held_s > self.held_s:  # a motion the person holds is paused, not late
            self.finish_time += held_s - self.held_s
        self.held_s = held_s
        if running and now > self.finish_time:
            after = now - self.started
            for b in self.decorated.iterate():
                if b.status == py_trees.common.Status.RUNNING and hasattr(b, "on_timeout"):
                    b.on_timeout(after)
            self.feedback_message = f"timed out after {after:.0f} s"
            self.decorated.stop(py_trees.common.Status.INVALID)
            return py_trees.common.Status.FAILURE
        # quiet once its child ended: a folded parent in the console shows the child's word
        self.feedback_message = f"{self.finish_time - now:.1f} s left" if running else ""
        return self.decorated.status


class RetryUntilSuccessful(py_trees.decorators.Retry):
    """py_trees' ``Retry`` (BT.CPP's ``RetryUntilSuccessful``) whose feedback counts the
    attempts in words, and is empty once its child succeeded (so that a folded parent in the
    console shows the child's word)."""

    def update(self) -> py_trees.common.Status:
        status = super().update()
        n, failed = self.num_failures, self.failures
        if status == py_trees.common.Status.SUCCESS:
            self.feedback_message = ""
        elif status == py_trees.common.Status.FAILURE:
            self.feedback_message = f"all {n} attempts failed"
        elif self.decorated.status == py_trees.common.Status.FAILURE:
            self.feedback_message = f"attempt {failed} of {n} failed: trying again"
        else:
            self.feedback_message = f"attempt {failed + 1} of {n}"
        return status


COMPOSITES = {  # tag: (py_trees class, memory)
    "Sequence": (py_trees.composites.Sequence, True),
    "ReactiveSequence": (py_trees.composites.Sequence, False),
    "Fallback": (py_trees.composites.Selector, True),
    "ReactiveFallback": (py_trees.composites.Selector, False),
}
PARALLEL = (Param("success_count", "int", -1, "children that must succeed (-1: all, or 1)"),
            Param("failure_count", "int", 1, "children whose failure fails it (1)"))
Make = Callable[[str, py_trees.behaviour.Behaviour, dict], py_trees.behaviour.Behaviour]
DECORATORS: dict[str, tuple[tuple[Param, ...], Make]] = {
    "RetryUntilSuccessful": ((Param("num_attempts", "int", REQUIRED),),
                             lambda n, c, p: RetryUntilSuccessful(n, c, p["num_attempts"])),
    "Timeout": ((Param("msec", "int", REQUIRED),),
                lambda n, c, p: SimTimeout(n, c, p["msec"] / 1000.0)),
    "Repeat": ((Param("num_cycles", "int", REQUIRED),),
               lambda n, c, p: py_trees.decorators.Repeat(n, c, p["num_cycles"])),
    "Inverter": ((), lambda n, c, p: py_trees.decorators.Inverter(n, c)),
    "ForceSuccess": ((), lambda n, c, p: py_trees.decorators.FailureIsSuccess(n, c)),
    "ForceFailure": ((), lambda n, c, p: py_trees.decorators.SuccessIsFailure(n, c)),
    "KeepRunningUntilFailure": ((), lambda n, c, p: py_trees.decorators.SuccessIsRunning(n, c)),
}
LEAVES = {"AlwaysSuccess": py_trees.behaviours.Success,
          "AlwaysFailure": py_trees.behaviours.Failure}
KNOWN = [*COMPOSITES, "Parallel", *DECORATORS, *LEAVES, "SubTree", *REGISTRY]


def params_of(tag: str) -> tuple[Param, ...]:
    if tag == "Parallel":
        return PARALLEL
    if tag in DECORATORS:
        return DECORATORS[tag][0]
    return REGISTRY[tag].params if tag in REGISTRY else ()


# ---------------------------------------------------------------- reading


def read(path: str | Path) -> Document:
    """The document in a tree file; TreeFileError naming the file and what is wrong."""
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise TreeFileError(f"{path}: cannot read: {exc.strerror or exc}") from None
    try:
        return parse(text)
    except TreeFileError as exc:
        raise TreeFileError(f"{path}: {exc}") from None


def parse(text: str) -> Document:
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise TreeFileError(f"invalid XML: {exc}") from None
    if root.tag != "root":
        raise TreeFileError(f"the document element is <{root.tag}>, not <root>")
    if root.get("BTCPP_format") != "4":
        raise TreeFileError('<root> needs BTCPP_format="4" (BehaviorTree.CPP v4 XML)')
    trees: dict[str, Node] = {}
    for el in root:
        if el.tag == "TreeNodesModel":
            continue  # written from the registry, not read
        if el.tag != "BehaviorTree":
            raise TreeFileError(f"<{el.tag}> in <root>: only <BehaviorTree> and "
                                "<TreeNodesModel> are allowed")
        tree_id = el.get("ID")
        if not tree_id:
            raise TreeFileError("a <BehaviorTree> without an ID")
        if tree_id in trees:
            raise TreeFileError(f"two BehaviorTrees with the ID {tree_id!r}")
        if len(el) != 1:
            raise TreeFileError(f"BehaviorTree {tree_id!r} has {len(el)} root nodes, not one")
        trees[tree_id] = _node(el[0])
    if not trees:
        raise TreeFileError("no <BehaviorTree> in the file")
    main = root.get("main_tree_to_execute")
    if main is None and len(trees) > 1:
        raise TreeFileError("several BehaviorTrees and no main_tree_to_execute")
    doc = Document(trees, main or next(iter(trees)))
    if doc.main not in trees:
        raise TreeFileError(f"main_tree_to_execute {doc.main!r} is not a BehaviorTree "
                            f"(there are: {', '.join(trees)})")
    for tree_id in trees:
        expand(doc, tree_id)  # every SubTree exists, none contains itself
    return doc


def _node(el: ET.Element) -> Node:
    attrs = dict(el.attrib)
    tag = el.tag
    if tag in ("Action", "Condition", "Control", "Decorator"):  # the explicit form
        if "ID" not in attrs:
            raise TreeFileError(f"<{tag}> without an ID")
        tag = attrs.pop("ID")
    name = attrs.pop("name", None)
    node = Node(tag, name, children=[_node(child) for child in el])
    where = f'<{tag} name="{name}">' if name else f"<{tag}>"
    if tag == "SubTree":
        node.subtree = attrs.pop("ID", None)
        if not node.subtree:
            raise TreeFileError(f"{where} without an ID")
        if attrs.pop("_autoremap", "true").lower() != "true":
            raise TreeFileError(f"{where}: py_trees has one blackboard, so a SubTree shares it "
                                '(_autoremap="true")')
        if attrs:
            raise TreeFileError(f"{where}: a SubTree takes ID, name and _autoremap only (no "
                                f"port remapping), not {', '.join(attrs)}")
        if node.children:
            raise TreeFileError(f"{where} has children")
        return node
    if tag not in KNOWN:
        raise TreeFileError(f"{where}: unknown node ID {tag!r}; known: {', '.join(KNOWN)}")
    count = len(node.children)
    if tag in COMPOSITES or tag == "Parallel":
        if count == 0:
            raise TreeFileError(f"{where} has no children")
    elif tag in DECORATORS:
        if count != 1:
            raise TreeFileError(f"{where} is a decorator: one child, not {count}")
    elif count:
        raise TreeFileError(f"{where} is a leaf: no children")
    if tag in COMPOSITES:
        node.extra = attrs  # memory="..." and the like: the checker reports them
        return node
    spec = REGISTRY.get(tag)
    for attr, text in attrs.items():
        param = next((p for p in params_of(tag) if p.name == attr), None)
        key = spec.key(attr) if spec else None
        try:
            if param is not None:
                node.ports[attr] = param.parse(text)
            elif key is not None:
                if parse_key(text) != key.key:
                    raise PortError(f"the behaviour always uses {{{key.key}}}")
            else:
                ports = [p.name for p in params_of(tag)] + [k.name for k in (spec.keys if spec else ())]
                raise PortError(f"unknown port; {tag}'s ports: {', '.join(ports) or 'none'}")
        except PortError as exc:
            raise TreeFileError(f"{where}: port {attr}: {exc}") from None
    return node


def expand(doc: Document, tree_id: str | None = None) -> Node:
    """The tree ``tree_id`` (the main one by default) with each SubTree put in its place."""
    def put(node: Node, inside: tuple[str, ...]) -> Node:
        if node.tag == "SubTree":
            if node.subtree not in doc.trees:
                raise TreeFileError(f"SubTree {node.subtree!r} is not a BehaviorTree (there "
                                    f"are: {', '.join(doc.trees)})")
            if node.subtree in inside:
                raise TreeFileError(f"SubTree {node.subtree!r} contains itself")
            root = put(doc.trees[node.subtree], (*inside, node.subtree))
            return dataclasses.replace(root, name=node.name or root.name, subtree=node.subtree)
        return dataclasses.replace(node, children=[put(c, inside) for c in node.children])
    tree_id = tree_id or doc.main
    return put(doc.trees[tree_id], (tree_id,))


# ---------------------------------------------------------------- building


def build(node: Node) -> py_trees.behaviour.Behaviour:
    """The py_trees tree of an expanded node; TreeFileError when a behaviour refuses its
    ports (a combination the constructor does not accept)."""
    name = node.label
    children = [build(child) for child in node.children]
    if node.tag in COMPOSITES:
        cls, memory = COMPOSITES[node.tag]
        return cls(name, memory=memory, children=children)
    if node.tag == "Parallel":
        success, failure = (node.ports.get(p.name, p.default) for p in PARALLEL)
        if failure != 1 or success not in (-1, 1):
            raise TreeFileError(f"Parallel {name!r}: py_trees fails on the first failure and "
                                "succeeds on all or on one: failure_count 1, success_count -1 "
                                "or 1")
        policy = (py_trees.common.ParallelPolicy.SuccessOnAll() if success == -1
                  else py_trees.common.ParallelPolicy.SuccessOnOne())
        return py_trees.composites.Parallel(name, policy, children)
    if node.tag in DECORATORS:
        return DECORATORS[node.tag][1](name, children[0], node.ports)
    if node.tag in LEAVES:
        return LEAVES[node.tag](name)
    try:
        return REGISTRY[node.tag].build(name, node.ports)
    except (ValueError, TypeError) as exc:
        raise TreeFileError(f'<{node.tag} name="{name}">: {exc}') from None


# ---------------------------------------------------------------- writing


def to_xml(doc: Document) -> str:
    """The document as BT.CPP v4 XML with the registry's TreeNodesModel: ``parse(to_xml(d))``
    is ``d``, so writing what was read again gives the same text."""
    root = ET.Element("root", {"BTCPP_format": "4", "main_tree_to_execute": doc.main})
    for tree_id, node in doc.trees.items():
        ET.SubElement(root, "BehaviorTree", {"ID": tree_id}).append(_element(node))
    root.append(nodes_model())
    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, "unicode") + "\n"


def _element(node: Node) -> ET.Element:
    attrs = {}
    if node.tag == "SubTree":
        attrs["ID"] = node.subtree
    if node.name is not None:
        attrs["name"] = node.name
    if node.tag == "SubTree":
        attrs["_autoremap"] = "true"
    attrs.update(node.extra)
    attrs.update({p.name: p.format(node.ports[p.name]) for p in params_of(node.tag)
                  if p.name in node.ports})
    el = ET.Element(node.tag, attrs)
    el.extend(_element(child) for child in node.children)
    return el


def nodes_model() -> ET.Element:
    """``<TreeNodesModel>``: every registered behaviour with its ports, for Groot2."""
    model = ET.Element("TreeNodesModel")
    for spec in SPECS:
        el = ET.SubElement(model, spec.kind, {"ID": spec.id})
        for p in spec.params:
            attrs = {"name": p.name, "type": TYPES.get(p.type, p.value_type)}
            if p.default is not None and p.default is not REQUIRED:
                attrs["default"] = p.format(p.default)
            doc = p.doc
            if p.choices and not all(c in doc for c in p.choices):
                doc = f"{doc} ({' | '.join(p.choices)})"
            ET.SubElement(el, "input_port", attrs).text = doc or None
        for k in spec.keys:
            tag = {"in": "input_port", "out": "output_port", "inout": "inout_port"}[k.access]
            attrs = {"name": k.name, "type": k.value_type, "default": f"{{{k.key}}}"}
            ET.SubElement(el, tag, attrs).text = k.doc or None
        fields = ET.SubElement(el, "MetadataFields")
        ET.SubElement(fields, "Metadata", {"description": spec.doc})
    return model
