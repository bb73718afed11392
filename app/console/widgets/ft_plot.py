"""A braille line plot of the wrist force over the last seconds: |F| and its components."""

from __future__ import annotations

import math
from collections.abc import Sequence

from rich.text import Text
from textual.widget import Widget

# braille dot bits for (x in 0..1, y in 0..3), y from the top of the cell
_DOTS = ((0x01, 0x08), (0x02, 0x10), (0x04, 0x20), (0x40, 0x80))
SERIES = (("|F|", "bold white"), ("fx", "red"), ("fy", "green"), ("fz", "dodger_blue1"))


def nice_ceiling(x: float) -> float:
    """The next of 1, 2, 5 x 10^n at or above ``x``."""
    if x <= 0:
        return 1.0
    exp = math.floor(math.log10(x))
    for m in (1, 2, 5, 10):
        if m * 10**exp >= x - 1e-9:
            return m * 10**exp
    return 10 ** (exp + 1)


def render_plot(samples: Sequence[tuple[float, float, float, float]], width: int, height: int,
                window_s: float, limit_n: float | None = None) -> Text:
    """``samples``: (t, fx, fy, fz). A ``width`` x ``height`` cell plot with a y axis on the
    left, newest samples on the right."""
    axis_w = 5
    w = max(4, width - axis_w)
    h = max(2, height - 1)
    out = Text(no_wrap=True, overflow="crop")
    if not samples:
        for row in range(h):
            out.append(" " * axis_w + "│" if row else "  0 N│", style="dim")
            out.append("\n")
        out.append(" " * axis_w + "no F/T samples yet", style="dim")
        return out
    t_end = samples[-1][0]
    series: list[list[tuple[float, float]]] = [[], [], [], []]
    for t, fx, fy, fz in samples:
        if t < t_end - window_s:
            continue
        series[0].append((t, math.sqrt(fx * fx + fy * fy + fz * fz)))
        series[1].append((t, fx))
        series[2].append((t, fy))
        series[3].append((t, fz))
    top = nice_ceiling(max(1.0, max(v for s in series for _, v in s)))
    low = min(v for s in series for _, v in s)
    bottom = -nice_ceiling(-low) if low < 0 else 0.0
    if bottom < 0 and -bottom < top * 0.1:
        bottom = -top * 0.1
    px_w, px_h = 2 * w, 4 * h
    bits = [[0] * w for _ in range(h)]
    owner = [[-1] * w for _ in range(h)]

    def ypix(v: float) -> int:
        frac = (v - bottom) / (top - bottom) if top > bottom else 0.0
        return min(px_h - 1, max(0, round((1 - frac) * (px_h - 1))))

    def xpix(t: float) -> int:
        frac = 1 - (t_end - t) / window_s
        return min(px_w - 1, max(0, round(frac * (px_w - 1))))

    def dot(x: int, y: int, k: int) -> None:
        cx, cy = x // 2, y // 4
        bits[cy][cx] |= _DOTS[y % 4][x % 2]
        if owner[cy][cx] < 0 or k < owner[cy][cx]:
            owner[cy][cx] = k

    zero = ypix(0.0)
    for x in range(0, px_w, 2):
        dot(x, zero, 9)
    if limit_n is not None and bottom <= limit_n <= top:
        ylim = ypix(limit_n)
        for x in range(0, px_w, 3):
            dot(x, ylim, 8)
    for k in range(3, -1, -1):  # |F| last, so it wins the colour of shared cells
        prev: tuple[int, int] | None = None
        for t, v in series[k]:
            x, y = xpix(t), ypix(v)
            if prev is not None and prev[0] == x:
                lo, hi = sorted((prev[1], y))
                for yy in range(lo, hi + 1):
                    dot(x, yy, k)
            elif prev is not None:
                lo, hi = sorted((prev[1], y))
                for yy in range(lo, hi + 1):  # a vertical jump keeps the line unbroken
                    dot(x, yy, k)
            else:
                dot(x, y, k)
            prev = (x, y)
    styles = [s for _, s in SERIES] + [""] * 4 + ["red", "grey42"]
    for row in range(h):
        if row == 0:
            label = f"{top:>4.0f}"
        elif row == h - 1:
            label = f"{bottom:>4.0f}"
        elif row == zero // 4:
            label = "   0"
        else:
            label = "    "
        out.append(label + "│", style="dim")
        for col in range(w):
            b = bits[row][col]
            if b:
                out.append(chr(0x2800 + b), style=styles[owner[row][col]])
            else:
                out.append(" ")
        out.append("\n")
    legend = Text(" " * axis_w, style="dim")
    for name, style in SERIES:
        legend.append(f" {name}", style=style)
    legend.append(f"  N, last {window_s:.0f} s", style="dim")
    if limit_n is not None and bottom <= limit_n <= top:
        legend.append("  limit", style="red")
    legend.truncate(width)
    out.append_text(legend)
    return out


class ForcePlot(Widget):
    """The plot; ``update_samples`` sets what it shows."""

    DEFAULT_CSS = """
    ForcePlot { height: 7; }
    """

    def __init__(self, window_s: float = 10.0, **kwargs) -> None:
        super().__init__(**kwargs)
        self.window_s = window_s
        self.samples: list[tuple[float, float, float, float]] = []
        self.limit_n: float | None = None

    def update_samples(self, samples, limit_n: float | None = None) -> None:
        self.samples = list(samples)
        self.limit_n = limit_n
        self.refresh()

    def render(self) -> Text:
        return render_plot(self.samples, self.size.width, self.size.height, self.window_s,
                           self.limit_n)
