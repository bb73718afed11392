"""``handover record camera``: record a RealSense camera's session through librealsense's
recorder, to play it back later as a camera (``backend: realsense``, ``playback: FILE``)."""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

from app.errors import BadInput
from hardware.hal import build_hal
from hardware.interfaces import HardwareError
from hardware.profile import DEFAULT_PROFILE, load_profile

CAMERAS = ("camera", "wrist_camera")
MAX_SECONDS = 3600.0


def register(sub) -> None:
    p = sub.add_parser("record", help="record a device's session to a file")
    rec = p.add_subparsers(dest="record_command", metavar="COMMAND", parser_class=type(p))
    c = rec.add_parser("camera", help="record a RealSense camera (colour and depth) to a .db3")
    c.add_argument("--profile", default=DEFAULT_PROFILE, help="profile name or YAML path")
    c.add_argument("--camera", default="camera", choices=CAMERAS,
                   help="which of the profile's cameras (default: camera)")
    c.add_argument("--seconds", type=float, required=True,
                   help="how long to record (of the HAL's clock: sim time in simulation)")
    c.add_argument("--out", required=True, metavar="FILE.db3",
                   help="the recording to write (a ROS 2 bag, as librealsense 2.59 writes)")
    c.set_defaults(func=run_camera)


def _check_out(out: str, prog: str) -> Path:
    path = Path(out)
    if path.suffix == ".bag":
        raise BadInput(f"--out {out}: librealsense 2.59 records ROS 2 bags: name it "
                       f"{path.with_suffix('.db3').name}", prog)
    if path.suffix != ".db3":
        raise BadInput(f"--out {out}: a recording is a .db3 file", prog)
    if path.exists():
        raise BadInput(f"--out {out}: already exists (remove it or name another)", prog)
    if not path.parent.is_dir():
        raise BadInput(f"--out {out}: no folder {path.parent}", prog)
    return path


def run_camera(args) -> int:
    prog = "handover record camera"
    if not (math.isfinite(args.seconds) and 0 < args.seconds <= MAX_SECONDS):
        raise BadInput(f"--seconds must be above 0 and at most {MAX_SECONDS:.0f}, "
                       f"got {args.seconds:g}", prog)
    out = _check_out(args.out, prog)
    profile = load_profile(args.profile)
    config = profile.device_configs().configs().get(args.camera)
    where = f"{profile.path}: devices.{args.camera}"
    if config is None:
        raise BadInput(f"{where}: the profile has no {args.camera}", prog)
    if config.backend != "realsense":
        raise BadInput(f"{where} has backend {config.backend}; record camera records a "
                       "realsense camera", prog)
    if config.playback is not None:
        raise BadInput(f"{where} plays {config.playback} back: it is a recording already", prog)
    hal = build_hal(profile)
    camera = hal.devices()[args.camera]
    camera.record_to = out
    try:
        frames = _record(hal, camera, args.seconds)
    except HardwareError as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 1
    finally:
        camera.disconnect()  # the recorder writes the file out
        hal.disconnect()
    size_mb = out.stat().st_size / 1e6 if out.exists() else 0.0
    print(f"recorded {frames} frames ({args.seconds:g} s) of {camera.source.description} "
          f"to {out} ({size_mb:.1f} MB)")
    return 0


def _record(hal, camera, seconds: float) -> int:
    """Capture frames for ``seconds`` of the HAL's clock; one progress line a second (a bar on
    a terminal). In lockstep simulation, time moves one frame period per frame."""
    camera.connect()
    period = 1.0 / camera.fps
    lockstep_frames = round(seconds * camera.fps) if hal.world is not None else None
    start, frames, shown = hal.now(), 0, 0
    with _Progress(seconds, camera.source.description) as progress:
        while (frames < lockstep_frames if lockstep_frames is not None
               else hal.now() - start < seconds):
            camera.capture_unposed()
            frames += 1
            if lockstep_frames is not None:
                hal.advance(period)  # lockstep: the world runs one frame period on
                elapsed = frames * period
            else:
                elapsed = min(hal.now() - start, seconds)
            done = frames == lockstep_frames or elapsed >= seconds
            if int(elapsed + 1e-9) > shown or done:
                shown = int(elapsed + 1e-9)
                progress.update(min(elapsed, seconds), frames)
    return frames


class _Progress:
    """A rich bar on a terminal, else one line a second on stderr."""

    def __init__(self, seconds: float, what: str) -> None:
        self.seconds, self.what = seconds, what
        self._bar = None
        self._wall = time.monotonic()

    def __enter__(self) -> _Progress:
        if sys.stderr.isatty():
            from rich.console import Console
            from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

            self._bar = Progress(TextColumn("recording {task.description}"), BarColumn(),
                                 TextColumn("{task.completed:.0f}/{task.total:.0f} s, "
                                            "{task.fields[frames]} frames"),
                                 TimeRemainingColumn(), console=Console(stderr=True))
            self._bar.start()
            self._task = self._bar.add_task(self.what, total=self.seconds, frames=0)
        return self

    def update(self, elapsed: float, frames: int) -> None:
        if self._bar is not None:
            self._bar.update(self._task, completed=elapsed, frames=frames)
        else:
            print(f"recording {self.what}: {elapsed:.0f}/{self.seconds:g} s, {frames} frames "
                  f"({time.monotonic() - self._wall:.1f} s of wall time)", file=sys.stderr,
                  flush=True)

    def __exit__(self, *exc) -> None:
        if self._bar is not None:
            self._bar.stop()
