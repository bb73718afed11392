"""The behaviour tree, live or replayed: status symbol and colour, feedback, time running.

Follow mode (on by default, key ``f``) keeps the running branch open and folds away what is
done or not yet started; a subtree the operator opens or closes by hand stays as they left it
until follow mode is switched again.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import ClassVar

from rich.text import Text
from textual.binding import Binding
from textual.reactive import reactive
from textual.widgets import Tree
from textual.widgets.tree import TreeNode

from app.console.session import as_snapshot
from app.runner import BehaviourSnapshot

STATUS_STYLE = {
    "RUNNING": ("●", "bold yellow"),
    "SUCCESS": ("✔", "green"),
    "FAILURE": ("✘", "bold red"),
    "INVALID": ("·", "grey50"),
}
KIND_MARK = {"sequence": "→", "selector": "?", "parallel": "⇉", "decorator": "◇"}


def fmt_duration(seconds: float) -> str:
    if seconds < 60:
        return f"{seconds:.1f}s"
    return f"{int(seconds // 60)}m{int(seconds % 60):02d}s"


class BehaviourTreeView(Tree[str]):
    """One node per behaviour; ``show(behaviours)`` updates it in place."""

    ICON_NODE = "▸ "
    ICON_NODE_EXPANDED = "▾ "

    BINDINGS: ClassVar[list] = [
        Binding("f", "toggle_follow", "Follow", show=False),
        Binding("e", "expand_everything", "Expand all", show=False),
        Binding("c", "collapse_everything", "Collapse all", show=False),
    ]

    follow: reactive[bool] = reactive(True)

    def __init__(self, **kwargs) -> None:
        super().__init__("(no tree yet)", **kwargs)
        self.guide_depth = 2
        self.auto_expand = False
        self._bt_nodes: dict[str, TreeNode[str]] = {}
        self._bt_ids: tuple[str, ...] = ()
        self._bt_labels: dict[str, str] = {}  # what each node shows now
        self._bt_took: dict[str, float] = {}
        self._bt_prev: dict[str, BehaviourSnapshot] = {}
        self._bt_pinned: dict[str, bool] = {}
        self._bt_rows: list[BehaviourSnapshot] = []
        self._bt_children: dict[str, list[str]] = {}
        self._bt_last_leaf = ""

    # -- public

    def show(self, behaviours: Sequence, reset_times: bool = False) -> None:
        rows = [as_snapshot(b) for b in behaviours]
        if not rows:
            return
        ids = tuple(b.id for b in rows)
        if ids != self._bt_ids:
            self._rebuild(rows)
        if reset_times:
            self._bt_took.clear()
            self._bt_prev.clear()
        for b in rows:
            before = self._bt_prev.get(b.id)
            if before is not None and before.status == "RUNNING" and b.status != "RUNNING":
                self._bt_took[b.id] = before.running_s
            elif b.status == "RUNNING":
                self._bt_took.pop(b.id, None)
            self._bt_prev[b.id] = b
        self._bt_rows = rows
        self._apply()

    def running_path(self) -> list[str]:
        """Names from the root to the deepest running behaviour."""
        path: list[str] = []
        for b in self._bt_rows:
            if b.status == "RUNNING":
                path = path[: b.depth] + [b.name]
        return path

    def title_for(self, base: str) -> str:
        """The panel title: what runs now, or where the tree was when it stopped."""
        path = self.running_path()
        if len(path) > 1:
            self._bt_last_leaf = path[-1]
            return f"{base} ▸ {path[-1]}"
        if self._bt_rows and self._bt_rows[0].status == "FAILURE" and self._bt_last_leaf:
            return f"{base} ▸ stopped in {self._bt_last_leaf}"
        return base

    def node_for(self, behaviour_id: str) -> TreeNode[str] | None:
        return self._bt_nodes.get(behaviour_id)

    # -- actions

    def action_toggle_follow(self) -> None:
        self.follow = not self.follow
        self._bt_pinned.clear()
        self.notify(f"follow the running branch: {'on' if self.follow else 'off'}",
                    timeout=2)

    def action_expand_everything(self) -> None:
        self.follow = False
        self._bt_pinned.clear()
        self.root.expand_all()

    def action_collapse_everything(self) -> None:
        self.follow = False
        self._bt_pinned.clear()
        self.root.collapse_all()
        self.root.expand()

    def watch_follow(self, follow: bool) -> None:
        self.border_subtitle = "follow ▶" if follow else "follow off (f)"
        if self._bt_rows:
            self._apply()

    # -- internals

    def _toggle_node(self, node: TreeNode[str]) -> None:  # a toggle by the operator
        super()._toggle_node(node)
        if node.data is not None:
            self._bt_pinned[node.data] = node.is_expanded

    def on_resize(self) -> None:
        self._bt_labels.clear()
        if self._bt_rows:
            self._apply()

    def _rebuild(self, rows: list[BehaviourSnapshot]) -> None:
        self._bt_last_leaf = ""
        self.clear()
        self._bt_nodes.clear()
        self._bt_labels.clear()
        self._bt_pinned.clear()
        self._bt_took.clear()
        self._bt_prev.clear()
        self._bt_children = {}
        root = rows[0]
        self.reset(root.name, root.id)
        self._bt_nodes[root.id] = self.root
        stack: list[tuple[int, BehaviourSnapshot]] = [(0, root)]
        composite = {b.id for i, b in enumerate(rows[:-1]) if rows[i + 1].depth > b.depth}
        for b in rows[1:]:
            while stack and stack[-1][0] >= b.depth:
                stack.pop()
            parent = stack[-1][1]
            self._bt_children.setdefault(parent.id, []).append(b.id)
            node = self._bt_nodes[parent.id]
            if b.id in composite:
                child = node.add(b.name, data=b.id, expand=True)
            else:
                child = node.add_leaf(b.name, data=b.id)
            self._bt_nodes[b.id] = child
            stack.append((b.depth, b))
        self._bt_ids = tuple(b.id for b in rows)
        self.root.expand()

    def _apply(self) -> None:
        width = max(20, self.scrollable_content_region.width or self.size.width or 40)
        by_id = {b.id: b for b in self._bt_rows}
        not_started = self._bt_rows[0].status == "INVALID"
        outline = self._outline() if not_started else set()
        deepest: TreeNode[str] | None = None
        for b in self._bt_rows:
            node = self._bt_nodes.get(b.id)
            if node is None:
                continue
            if node.allow_expand and node is not self.root:
                pinned = self._bt_pinned.get(b.id)
                want = pinned if pinned is not None else (
                    (b.status in ("RUNNING", "FAILURE") or b.id in outline)
                    if self.follow else None)
                if want is True and not node.is_expanded:
                    node.expand()
                elif want is False and node.is_expanded:
                    node.collapse()
            summary = ""
            if node.allow_expand and not node.is_expanded and not b.feedback:
                summary = self._summary(b.id, by_id)
            label = self._label(b, width - 2 * (b.depth + 1) - 2, summary)
            key = f"{b.status}|{label.plain}"
            if self._bt_labels.get(b.id) != key:
                self._bt_labels[b.id] = key
                node.set_label(label)
            if b.status == "RUNNING":
                deepest = node
        if self.follow and deepest is not None:
            self.call_after_refresh(self._scroll_into_view, deepest)

    def _outline(self) -> set[str]:
        """Before the first tick: the top selector open on its first choice, so that the
        task's stages show."""
        top = {b.id for b in self._bt_rows if b.kind == "selector" and b.depth <= 1}
        keep = set()
        for bid, children in self._bt_children.items():
            if bid in top:
                keep.add(bid)
                if children:
                    keep.add(children[0])
        return keep

    def _scroll_into_view(self, node: TreeNode[str]) -> None:
        line = node.line
        if line < 0:
            return
        top = self.scroll_offset.y
        height = self.scrollable_content_region.height
        if not top <= line < top + height:
            self.scroll_to_line(max(0, line - height // 2), animate=False)

    def _summary(self, bid: str, by_id: dict[str, BehaviourSnapshot]) -> str:
        """A folded composite shows the word of its last child that ran."""
        for cid in reversed(self._bt_children.get(bid, [])):
            child = by_id.get(cid)
            if child is None or child.status == "INVALID":
                continue
            if child.feedback:
                return f"{child.name}: {child.feedback}"
            deeper = self._summary(cid, by_id)
            if deeper:
                return deeper
        return ""

    def _label(self, b: BehaviourSnapshot, width: int, summary: str) -> Text:
        symbol, style = STATUS_STYLE.get(b.status, ("?", "magenta"))
        text = Text()
        text.append(f"{symbol} ", style=style)
        mark = KIND_MARK.get(b.kind)
        if mark:
            text.append(f"{mark} ", style="dim")
        name_style = "bold" if b.status == "RUNNING" else ("red" if b.status == "FAILURE" else "")
        if b.status == "INVALID":
            name_style = "grey62"
        text.append(b.name, style=name_style)
        if b.status == "RUNNING" and b.running_s > 0:
            text.append(f" {fmt_duration(b.running_s)}", style="yellow")
        elif b.id in self._bt_took and b.status in ("SUCCESS", "FAILURE") and b.kind == "behaviour":
            text.append(f" {fmt_duration(self._bt_took[b.id])}", style="dim")
        words = b.feedback or summary
        if words:
            room = width - len(text.plain) - 2
            if room >= 8:
                if len(words) > room:
                    words = words[: room - 1] + "…"
                fb_style = "red" if b.status == "FAILURE" else ("italic" if not b.feedback
                                                                else "")
                text.append("  ")
                text.append(words, style=f"dim {fb_style}".strip() if b.status != "RUNNING"
                            else fb_style or "")
        return text
