"""The tree checker: what makes a tree file refused at load and ``handover tree check`` exit 1.

- keys: every blackboard key a behaviour reads is written by a behaviour before it in tick
  order (depth first), or by a declared external writer (``EXTERNAL_WRITERS``: the safety
  layer the runner sets up);
- access: the ports a behaviour declares (``behaviors.registry``) match the keys its
  blackboard clients register: it may read what it reads and write what it writes, and
  declares every key of its own client;
- names: the children of a node have different names;
- memory: each composite's memory is its tag (Sequence/Fallback remember the running child,
  ReactiveSequence/ReactiveFallback do not), never an attribute;
- ports: every required port is set (values are typed when read: a bad one makes the file
  unreadable instead);
- guard: the root is a ReactiveSequence whose first child is the safety guard (a
  ReactiveSequence of EmergencyStop, ContactForceLimit, SpeedAndSeparation, MakeWay), the task
  after it, so the guard runs first on every tick.
"""

from __future__ import annotations

from dataclasses import dataclass

import py_trees

from behaviors.registry import EXTERNAL_WRITERS, REGISTRY, REQUIRED, SAFETY_GUARD
from trees.document import COMPOSITES, Document, Node, build, expand, params_of


@dataclass(frozen=True)
class Finding:
    rule: str  # keys | access | names | memory | ports | guard
    where: tuple[str, ...]  # the names from the root to the node
    message: str

    def __str__(self) -> str:
        return f"{' > '.join(self.where)}: {self.message}"


def check(doc: Document) -> list[Finding]:
    """Every finding in the document's main tree, in tick order within each rule."""
    tree = expand(doc)
    findings = [*_names(tree), *_memory(tree), *_ports(tree), *_guard(tree), *_keys(tree)]
    if not any(f.rule == "ports" for f in findings):  # else it cannot be built
        root = build(tree)
        findings += _access(tree, root)
        release(root)
    return findings


def release(root: py_trees.behaviour.Behaviour) -> None:
    """Unregister the blackboard clients of a tree that will not run (py_trees keeps every
    client in a process-wide registry, which the console shows)."""
    for b in root.iterate():
        for client in _clients(b):
            client.unregister(clear=False)


def _names(tree: Node) -> list[Finding]:
    out = []
    for node, path in tree.walk():
        labels = [c.label for c in node.children]
        for label in dict.fromkeys(x for x in labels if labels.count(x) > 1):
            out.append(Finding("names", path, f"{labels.count(label)} children are named "
                                              f"{label!r}: names must be unique within a parent"))
    return out


def _memory(tree: Node) -> list[Finding]:
    out = []
    for node, path in tree.walk():
        if node.tag in COMPOSITES and node.extra:
            attrs = " ".join(f'{k}="{v}"' for k, v in node.extra.items())
            out.append(Finding("memory", path, f"a {node.tag} with {attrs}: its memory is its "
                               "tag, Sequence/Fallback (py_trees memory=True) or "
                               "ReactiveSequence/ReactiveFallback (memory=False)"))
    return out


def _ports(tree: Node) -> list[Finding]:
    out = []
    for node, path in tree.walk():
        for p in params_of(node.tag):
            if p.default is REQUIRED and p.name not in node.ports:
                choices = f": one of {', '.join(p.choices)}" if p.choices else ""
                out.append(Finding("ports", path, f"{node.tag} needs port {p.name} "
                                                  f"({p.type}{choices})"))
    return out


def _guard(tree: Node) -> list[Finding]:
    where = (tree.label,)
    if tree.tag != "ReactiveSequence":
        return [Finding("guard", where, f"the root is a {tree.tag}: it must be a "
                        "ReactiveSequence, so that the safety guard runs first on every tick")]
    guard = tree.children[0]
    leaves = [c.tag for c in guard.children]
    if guard.tag != "ReactiveSequence" or leaves != list(SAFETY_GUARD):
        found = f"{guard.tag} {guard.label!r}" + (f" of {', '.join(leaves)}" if leaves else "")
        return [Finding("guard", where, "the root's first child must be the safety guard, a "
                        f"ReactiveSequence of {', '.join(SAFETY_GUARD)}; it is a {found}")]
    if len(tree.children) < 2:
        return [Finding("guard", where, "nothing after the safety guard: the task goes there")]
    return []


def _keys(tree: Node) -> list[Finding]:
    written = set(EXTERNAL_WRITERS)
    out = []
    for node, path in tree.walk():
        spec = REGISTRY.get(node.tag)
        if spec is None:
            continue
        for key in spec.reads(node.ports):
            if key not in written:
                out.append(Finding("keys", path, f"{node.tag} reads {key}, which nothing "
                                   "writes before it in tick order"))
        written.update(spec.writes(node.ports))
    return out


def _access(tree: Node, root: py_trees.behaviour.Behaviour) -> list[Finding]:
    out = []

    def visit(node: Node, b: py_trees.behaviour.Behaviour, path: tuple[str, ...]) -> None:
        path = (*path, node.label)
        spec = REGISTRY.get(node.tag)
        if spec is not None:
            reads, writes = spec.reads(node.ports), spec.writes(node.ports)
            clients = _clients(b)
            readable = {k for c in clients for k in c.read | c.write | c.exclusive}
            writable = {k for c in clients for k in c.write | c.exclusive}
            own = {k for c in b.blackboards for k in c.read | c.write | c.exclusive}
            for key in writes:
                if key not in writable:
                    out.append(Finding("access", path, f"{node.tag} declares it writes {key}, "
                                       "but its blackboard client has no write access to it"))
            for key in reads:
                if key not in readable:
                    out.append(Finding("access", path, f"{node.tag} declares it reads {key}, "
                                       "but its blackboard client does not register it"))
            for key in sorted(own - set(reads) - set(writes)):
                out.append(Finding("access", path, f"{node.tag} registers {key} on its "
                                   "blackboard client, but declares no port for it"))
        for child_node, child in zip(node.children, b.children, strict=True):
            visit(child_node, child, path)

    visit(tree, root, ())
    return out


def _clients(b: py_trees.behaviour.Behaviour) -> list[py_trees.blackboard.Client]:
    """The blackboard clients a behaviour holds: its own (attached) and any other it keeps,
    such as the safety layer's."""
    held = [v for v in vars(b).values() if isinstance(v, py_trees.blackboard.Client)]
    return list(b.blackboards) + [c for c in held if all(c is not o for o in b.blackboards)]
