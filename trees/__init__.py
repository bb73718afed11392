"""Behaviour trees as data: BehaviorTree.CPP v4 XML files (``trees/document.py``) built into
py_trees trees from the behaviours in ``behaviors/registry.py`` and checked before they run
(``trees/check.py``). The product's tree is ``trees/handover.xml``."""

from __future__ import annotations

from pathlib import Path

import py_trees

from trees.check import Finding, check
from trees.document import Document, TreeFileError, build, expand, read

PRODUCT_TREE = Path(__file__).with_name("handover.xml")


class TreeRefused(TreeFileError):
    """A readable tree file the checker refuses: its findings, on one line."""

    def __init__(self, path: Path, findings: list[Finding]) -> None:
        super().__init__(f"{path}: tree refused: " + "; ".join(map(str, findings)))
        self.findings = findings


def read_checked(path: str | Path | None = None) -> Document:
    """A tree file (the product's by default) read and checked: TreeFileError for a file that
    is no tree, TreeRefused for one the checker refuses."""
    path = Path(path) if path is not None else PRODUCT_TREE
    doc = read(path)
    findings = check(doc)
    if findings:
        raise TreeRefused(path, findings)
    return doc


def load_tree(path: str | Path | None = None) -> py_trees.behaviour.Behaviour:
    """A fresh py_trees tree from a tree file (the product's by default), checked first."""
    return build(expand(read_checked(path)))


__all__ = ["PRODUCT_TREE", "TreeFileError", "TreeRefused", "load_tree", "read_checked"]
