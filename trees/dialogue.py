"""The dialogue subtree of the product's tree (``Dialogue`` in ``trees/handover.xml``):
listen, understand, clarify, confirm."""

from __future__ import annotations

import py_trees

from behaviors.dialogue.behaviours import DEFAULT_TIMEOUT_S, OBJECTS_KEY
from trees import PRODUCT_TREE
from trees.document import build, expand, read


def create_dialogue_subtree(name: str = "Dialogue", timeout_s: float = DEFAULT_TIMEOUT_S,
                            objects_key: str = OBJECTS_KEY) -> py_trees.composites.Sequence:
    """Listen → Understand → Clarify → Confirm: SUCCESS means a confirmed ``/dialogue/target``.
    ``timeout_s`` and ``objects_key`` replace those ports of each behaviour in it."""
    tree = expand(read(PRODUCT_TREE), "Dialogue")
    tree.name = name
    for leaf in tree.children:
        leaf.ports = {**leaf.ports, "timeout_s": timeout_s, "objects": objects_key}
    return build(tree)
