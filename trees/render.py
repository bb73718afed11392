"""Drawings of a tree, without statuses: text (``handover tree show``, the README), graphviz
dot (py_trees' own export) and SVG (drawn here: py_trees renders SVG through graphviz's
``dot`` program, which this project does not install)."""

from __future__ import annotations

from xml.sax.saxutils import escape

import py_trees

from behaviors.registry import REGISTRY
from trees.check import release
from trees.document import COMPOSITES, DECORATORS, Document, Node, build, expand, params_of


def describe(node: Node) -> str:
    """A node's type, memory and the ports its file sets: ``Sequence (memory=True)``,
    ``MoveArm target=above_grasp dz=0.1``."""
    text = node.tag
    if node.tag in COMPOSITES:
        text += f" (memory={COMPOSITES[node.tag][1]})"
    for p in params_of(node.tag):
        if p.name in node.ports:
            value = p.format(node.ports[p.name])
            text += f" {p.name}=" + (f'"{value}"' if " " in value or not value else value)
    if node.subtree:
        text += f"  [SubTree {node.subtree}]"
    return text


def _rows(tree: Node) -> list[tuple[str, int, Node]]:
    """(the branch drawing before the name, depth, node) in tick order."""
    rows = []

    def walk(node: Node, lead: str, indent: str, depth: int) -> None:
        rows.append((lead, depth, node))
        for i, child in enumerate(node.children):
            last = i == len(node.children) - 1
            walk(child, indent + ("└── " if last else "├── "), indent + ("    " if last else "│   "),
                 depth + 1)

    walk(tree, "", "", 0)
    return rows


def show(doc: Document) -> str:
    """The main tree drawn as text: each node's name, then its type and ports."""
    rows = [(lead + node.label, describe(node)) for lead, _, node in _rows(expand(doc))]
    width = max(len(name) for name, _ in rows) + 2
    return "".join(f"{name:<{width}}{kind}\n" for name, kind in rows)


def dot(doc: Document) -> str:
    """Graphviz text of the main tree, from py_trees' dot export."""
    root = build(expand(doc))
    try:
        return py_trees.display.dot_tree(root).to_string()
    finally:
        release(root)


ROW_PX, INDENT_PX, CHAR_PX, PAD_PX = 26, 24, 7.3, 8  # 12 px monospace
FILL = {"Sequence": "#dbe9f7", "ReactiveSequence": "#c4dbf2", "Fallback": "#fbe5cc",
        "ReactiveFallback": "#f7d3a8", "Parallel": "#e3d9f2"}


def svg(doc: Document) -> str:
    """The main tree as an SVG picture: one row per node, boxes joined by elbow lines."""
    rows = _rows(expand(doc))
    parts, boxes = [], {}
    width = 0.0
    for i, (_, depth, node) in enumerate(rows):
        x, y = 10 + depth * INDENT_PX, 10 + i * ROW_PX
        box_w = len(node.label) * CHAR_PX + 2 * PAD_PX
        kind = describe(node)
        fill = FILL.get(node.tag, "#f2e6c9" if node.tag in DECORATORS else "#ffffff")
        if node.tag in REGISTRY and REGISTRY[node.tag].kind == "Condition":
            fill = "#e1f0d8"
        boxes[id(node)] = (x, y)
        parts.append(f'<rect x="{x}" y="{y}" width="{box_w:.0f}" height="20" rx="4" '
                     f'fill="{fill}" stroke="#555"/>')
        parts.append(f'<text x="{x + PAD_PX}" y="{y + 14}">{escape(node.label)}</text>')
        parts.append(f'<text x="{x + box_w + 8:.0f}" y="{y + 14}" fill="#666">'
                     f'{escape(kind)}</text>')
        width = max(width, x + box_w + 8 + len(kind) * CHAR_PX)
    lines = []
    for _, _, node in rows:
        px, py = boxes[id(node)]
        for child in node.children:
            cx, cy = boxes[id(child)]
            lines.append(f'<path d="M{px + 10} {py + 20} V{cy + 10} H{cx}" fill="none" '
                         'stroke="#999"/>')
    height = 20 + len(rows) * ROW_PX
    return (f'<svg xmlns="http://www.w3.org/2000/svg" width="{width + 10:.0f}" '
            f'height="{height}" font-family="monospace" font-size="12">\n'
            + "\n".join(lines + parts) + "\n</svg>\n")
