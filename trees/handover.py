"""The product's tree, ``trees/handover.xml``: perceive → listen → resolve (clarify) → confirm
→ grasp → carry → hand over (or put back) → retreat home → report, under an eternal safety
guard. ``handover tree show`` draws it."""

from __future__ import annotations

import py_trees

from trees import load_tree


def create_pick_and_handover_tree() -> py_trees.behaviour.Behaviour:
    """A fresh, checked instance of the product's tree."""
    return load_tree()
