"""``handover calibrate camera``: find where a camera is by showing it a ChArUco board from
``--poses`` arm poses (``app/camera_calibration.py``), and write the result to the file the
camera's ``calibration:`` field names, or ``--out``. The profile itself is never written."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from app.camera_calibration import (
    DEFAULT_POSES,
    MIN_POSES,
    MOUNTS,
    CalibrationFailed,
    calibrate,
    calibration_scene,
)
from app.errors import BadInput
from hardware.camera_calibration import save
from hardware.hal import build_hal
from hardware.interfaces import HardwareError
from hardware.profile import DEFAULT_PROFILE, load_profile

PROG = "handover calibrate camera"


def _poses(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid int value: {text!r}") from None
    if value < MIN_POSES:
        raise argparse.ArgumentTypeError(f"at least {MIN_POSES} poses are needed, got {value}")
    return value


def register(sub) -> None:
    p = sub.add_parser("calibrate", help="calibration tools")
    cal = p.add_subparsers(dest="calibrate_command", metavar="COMMAND", parser_class=type(p))
    c = cal.add_parser("camera", help="where a camera is: hand-eye calibration with a ChArUco "
                                      "board, written to the camera's calibration file")
    c.add_argument("--profile", default=DEFAULT_PROFILE, help="profile name or YAML path")
    c.add_argument("--camera", default="camera", choices=list(MOUNTS),
                   help="camera: fixed over the table (eye-to-hand, the board on the hand); "
                        "wrist_camera: on the hand (eye-in-hand, the board on the table)")
    c.add_argument("--poses", type=_poses, default=DEFAULT_POSES,
                   help=f"arm poses to show the board from (default {DEFAULT_POSES}, at least "
                        f"{MIN_POSES})")
    c.add_argument("--out", default=None, help="write here instead of the camera's "
                                               "calibration: file")
    c.add_argument("--seed", type=int, default=0, help="seed of the poses (and of the sim)")
    c.add_argument("--json", action="store_true", help="print one JSON object")
    c.set_defaults(func=run_camera)


def target_file(profile, camera: str, out: str | None) -> Path:
    """Where the result goes: ``--out``, else the camera config's ``calibration:`` file."""
    config = getattr(profile.device_configs(), camera, None)
    if config is None:
        raise BadInput(f"{profile.path}: the profile has no {camera}", prog=PROG)
    arm = profile.device_configs().arm
    if config.backend == "mujoco" and arm.backend != "mujoco" and \
            getattr(arm, "simulator", "none") != "franky_sim":
        raise BadInput(f"{profile.path}: {camera} is a MuJoCo stand-in, which does not see the "
                       "real arm: there is nothing to calibrate", prog=PROG)
    named = out or getattr(config, "calibration", None)
    if not named:
        how = ("set its calibration: FILE or give --out FILE" if "calibration" in
               type(config).model_fields else f"give --out FILE (a {config.backend} {camera} "
               "has no calibration: field)")
        raise BadInput(f"{profile.path}: devices.{camera} names no calibration file: {how}",
                       prog=PROG)
    target = Path(named)
    if not target.parent.is_dir():
        raise BadInput(f"{target}: directory {target.parent} does not exist", prog=PROG)
    return target


def uncalibrated(profile, camera: str):
    """The profile without ``camera``'s calibration file: the calibration makes that file (the
    first time it is not there yet) and needs only the camera's frames."""
    devices = dict(profile.devices)
    devices[camera] = {k: v for k, v in devices[camera].items() if k != "calibration"}
    return dataclasses.replace(profile, devices=devices)


def run_camera(args: argparse.Namespace) -> int:
    profile = load_profile(args.profile)
    if profile.is_template:  # refused before anything is said of a calibration
        raise BadInput(profile.template_problem(), prog=PROG)
    target = target_file(profile, args.camera, args.out)
    stream = sys.stderr if args.json else sys.stdout

    def progress(line: str) -> None:
        print(line, file=stream, flush=True)

    mount = MOUNTS[args.camera].replace("_", "-")
    progress(f"calibrating {args.camera} ({mount}) on profile {profile.name}: {args.poses} "
             f"poses, seed {args.seed}")
    hal = build_hal(uncalibrated(profile, args.camera), scene=calibration_scene(args.camera),
                    seed=args.seed)
    try:
        hal.connect()
        outcome = calibrate(hal, args.camera, args.poses, args.seed, progress)
    except (CalibrationFailed, HardwareError) as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 1
    finally:
        hal.disconnect()
    save(outcome.calibration, target)
    f = outcome.figures
    if args.json:
        cal = outcome.calibration
        print(json.dumps({
            "profile": profile.name, "camera": args.camera, "mount": cal.mount,
            "out": str(target), "transform": cal.to_json()["transform"], **f,
            "truth_translation_error_mm": f.get("truth_translation_error_mm"),
            "truth_rotation_error_deg": f.get("truth_rotation_error_deg"),
            "per_pose": [{"pose": s.index + 1, "used": s.used,
                          "corners": 0 if s.ids is None else len(s.ids), "note": s.note}
                         for s in outcome.samples]}))
        return 0
    print(f"{args.camera}: {f['poses_used']} of {f['poses']} poses used, residual "
          f"{f['residual_mm']:.2f} mm {f['residual_deg']:.3f} deg, reprojection "
          f"{f['reprojection_rms_px']:.3f} px")
    if "truth_translation_error_mm" in f:
        print(f"against the simulated camera's true pose: {f['truth_translation_error_mm']:.2f} "
              f"mm, {f['truth_rotation_error_deg']:.3f} deg")
    print(f"wrote {target}")
    return 0
