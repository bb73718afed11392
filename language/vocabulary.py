"""The kinds and colours of objects the robot knows, and the words that mean each.

The one list: the simulated world builds these objects, perception names them, the speech
grammar and the parser understand them, and the benchmarks and scenarios draw from them.
"""

from __future__ import annotations

KIND_WORDS: dict[str, tuple[str, ...]] = {
    "cup": ("cup", "mug", "teacup", "beaker", "tumbler", "glass", "coffee cup", "tea cup"),
    "ball": ("ball", "sphere", "orb", "globe"),
    "box": ("box", "cube", "block", "carton", "crate", "package", "parcel", "brick"),
    "bottle": ("bottle", "flask", "water bottle"),
    "can": ("can", "tin", "canister", "soda can", "tin can", "soda"),
}
COLOR_WORDS: dict[str, tuple[str, ...]] = {
    "red": ("red", "reddish", "crimson", "scarlet", "maroon", "cherry"),
    "green": ("green", "greenish", "lime", "emerald", "olive"),
    "blue": ("blue", "bluish", "blueish", "navy", "azure", "cyan", "turquoise", "sky blue"),
    "yellow": ("yellow", "yellowish", "gold", "golden", "lemon", "mustard"),
    "orange": ("orange", "orangish", "orangey", "orangy", "amber", "tangerine"),
    "purple": ("purple", "purplish", "violet", "lilac", "lavender", "mauve", "magenta", "plum"),
}
KINDS: tuple[str, ...] = tuple(KIND_WORDS)
COLORS: tuple[str, ...] = tuple(COLOR_WORDS)
#: Colours outside the palette: parsed so that "the pink cup" is not found rather than
#: silently matched to any cup.
OTHER_COLORS = ("pink", "white", "black", "grey", "gray", "brown", "silver", "beige", "teal")
