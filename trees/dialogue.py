"""The dialogue subtree: listen, understand, clarify, confirm."""

from __future__ import annotations

import py_trees

from behaviors.dialogue.behaviours import (
    DEFAULT_TIMEOUT_S,
    OBJECTS_KEY,
    Clarify,
    Confirm,
    Listen,
    Understand,
)


def create_dialogue_subtree(name: str = "Dialogue", timeout_s: float = DEFAULT_TIMEOUT_S,
                            objects_key: str = OBJECTS_KEY) -> py_trees.composites.Sequence:
    """Listen → Understand → Clarify → Confirm: SUCCESS means a confirmed ``/dialogue/target``."""
    seq = py_trees.composites.Sequence(name=name, memory=True)
    seq.add_children([
        Listen(prompt="What would you like me to bring you?", timeout_s=timeout_s,
               objects_key=objects_key),
        Understand(timeout_s=timeout_s, objects_key=objects_key),
        Clarify(timeout_s=timeout_s, objects_key=objects_key),
        Confirm(timeout_s=timeout_s, objects_key=objects_key),
    ])
    return seq
