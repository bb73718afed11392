"""The robot panel: arm, gripper, wrist force (with its plot) and the person's separation."""

from __future__ import annotations

import math

from rich.text import Text
from textual.app import ComposeResult
from textual.containers import VerticalScroll
from textual.widgets import Static

from app.console.session import Telemetry
from app.console.widgets.ft_plot import ForcePlot

BLOCKS = "▁▂▃▄▅▆▇█"
ZONE_STYLE = {"intimate": "bold white on red", "personal": "black on yellow",
              "social": "black on green", "beyond social": "black on green",
              "unknown": "white on grey35"}
MOTION_STYLE = {"running": "bold yellow", "reached": "green", "stopped": "bold red",
                "failed": "bold red", "idle": "dim"}


def joint_bars(q: list[float], lower: list[float] | None, upper: list[float] | None) -> Text:
    """One block per joint: where it stands between its limits (red near a limit)."""
    text = Text()
    for i, v in enumerate(q):
        if lower is None or upper is None:
            text.append("·")
            continue
        frac = (v - lower[i]) / (upper[i] - lower[i]) if upper[i] > lower[i] else 0.5
        frac = min(1.0, max(0.0, frac))
        style = "red" if frac < 0.05 or frac > 0.95 else "cyan"
        text.append(BLOCKS[min(7, int(frac * 8))], style=style)
    return text


def zone_scale(distance: float | None, zones: tuple[float, float, float], width: int) -> Text:
    """0 .. beyond the social zone, coloured by zone, with the person marked."""
    intimate, personal, social = zones
    span = social * 1.15
    width = max(10, width)
    text = Text()
    marker = None
    if distance is not None and math.isfinite(distance):
        marker = min(width - 1, max(0, int(distance / span * width)))
    for i in range(width):
        d = (i + 0.5) / width * span
        style = "red" if d < intimate else ("yellow" if d < personal else (
            "green" if d < social else "dark_green"))
        if i == marker:
            text.append("●", style=f"bold white on {style}")
        else:
            text.append("━", style=style)
    return text


class RobotPanel(VerticalScroll):
    """Fed with ``show(telemetry, ft_samples)``."""

    DEFAULT_CSS = """
    RobotPanel { height: 1fr; }
    RobotPanel > #robot-state { height: auto; }
    RobotPanel > #robot-person { height: auto; }
    RobotPanel > ForcePlot { height: 6; }
    """

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.zones = (0.45, 1.2, 3.6)
        self.telemetry: Telemetry | None = None

    def compose(self) -> ComposeResult:
        yield Static("waiting for the robot…", id="robot-state")
        yield ForcePlot(id="robot-ft")
        yield Static("", id="robot-person")

    def set_zones(self, zones: tuple[float, float, float]) -> None:
        self.zones = zones

    def on_resize(self) -> None:
        # the plot takes what the text leaves (the text needs about nine lines)
        height = self.scrollable_content_region.height
        self.query_one(ForcePlot).styles.height = max(5, min(14, height - 9))
        if self.telemetry is not None:
            self._render_text(self.telemetry)

    def show(self, tm: Telemetry | None, ft) -> None:
        if tm is None:
            return
        self.telemetry = tm
        self._render_text(tm)
        self.query_one(ForcePlot).update_samples(ft, tm.force_limit_n)

    def _render_text(self, tm: Telemetry) -> None:
        width = max(20, self.scrollable_content_region.width or 38)
        wide = width >= 56
        t = Text(no_wrap=True, overflow="ellipsis")
        t.append("Arm     ", style="bold")
        t.append(tm.motion.upper(), style=MOTION_STYLE.get(tm.motion, ""))
        if tm.tcp_speed is not None:
            t.append(f"  {tm.tcp_speed:.2f} m/s")
        if tm.allowed_speed_mps is not None:
            t.append(f" (cap {tm.allowed_speed_mps:.2f})", style="dim")
        if tm.motion_message and wide:
            t.append(f"  {tm.motion_message}", style="dim")
        t.append("\n")
        if tm.tcp is not None:
            x, y, z = tm.tcp
            t.append("TCP     ", style="bold")
            t.append(f"x {x + 0.0:+.3f}  y {y + 0.0:+.3f}  z {z + 0.0:+.3f} m\n")
        if tm.q is not None:
            t.append("Joints  ", style="bold")
            t.append_text(joint_bars(tm.q, tm.q_lower, tm.q_upper))
            degrees = " ".join(str(round(math.degrees(v))) for v in tm.q)
            t.append(f"  {degrees}°" if wide or len(degrees) + 17 < width else "", style="dim")
            t.append("\n")
        t.append("Gripper ", style="bold")
        if tm.gripper_width_m is not None:
            frac = min(1.0, max(0.0, tm.gripper_width_m / max(tm.gripper_max_m, 1e-6)))
            n = 10
            filled = round(frac * n)
            t.append("▐" + "█" * filled + "░" * (n - filled) + "▌", style="cyan")
            t.append(f" {tm.gripper_width_m * 1000:.0f} mm")
            t.append("  holding" if tm.grasped else "  empty",
                     style="bold green" if tm.grasped else "dim")
        else:
            t.append("?", style="red")
        t.append("\n")
        t.append("F/T     ", style="bold")
        if tm.force is not None:
            fx, fy, fz = tm.force
            norm = math.sqrt(fx * fx + fy * fy + fz * fz)
            style = "bold red" if norm > 0.8 * tm.force_limit_n else ""
            t.append(f"|F| {norm:5.1f} N", style=style)
            t.append(f"  {fx:+.1f} {fy:+.1f} {fz:+.1f}", style="dim")
            if wide:
                t.append(f"  limit {tm.force_limit_n:.0f} N", style="dim")
        else:
            t.append("?", style="red")
        for name, err in tm.errors.items():
            t.append(f"\n{name}: {err}", style="bold red")
        self.query_one("#robot-state", Static).update(t)

        p = Text(no_wrap=True, overflow="ellipsis")
        p.append("Person  ", style="bold")
        if tm.distance_m is not None:
            p.append(f"{tm.distance_m:.2f} m ")
        zone = tm.zone or "unknown"
        p.append(f" {zone.upper()} ", style=ZONE_STYLE.get(zone, ""))
        if tm.distance_m is None:
            p.append(" not tracked", style="dim")
        if tm.allowed_speed_mps is not None:
            cap = tm.allowed_speed_mps
            p.append(f" cap {cap:.2f} m/s", style="bold red" if cap == 0 else "")
        p.append("\n")
        p.append("        ")
        p.append_text(zone_scale(tm.distance_m, self.zones, width - 8))
        if tm.zone_reason and wide:
            p.append(f"\n        {tm.zone_reason}", style="dim")
        self.query_one("#robot-person", Static).update(p)
