"""``handover hw check``: connect every device of a profile, read each once, disconnect."""

from __future__ import annotations

import json
import time

from hardware.hal import build_hal
from hardware.interfaces import HardwareError
from hardware.profile import DEFAULT_PROFILE, load_profile


def register(sub) -> None:
    p = sub.add_parser("hw", help="hardware tools")
    hw = p.add_subparsers(dest="hw_command", metavar="COMMAND", parser_class=type(p))
    c = hw.add_parser("check", help="connect, read and disconnect every device of a profile")
    c.add_argument("--profile", default=DEFAULT_PROFILE, help="profile name or YAML path")
    c.add_argument("--json", action="store_true", help="print one JSON object")
    c.set_defaults(func=run_check)


def check_devices(hal) -> dict[str, dict]:
    """Per device: ``ok`` and its readings, or ``ok: false`` and the reason."""
    report: dict[str, dict] = {}
    if hal.world is not None:
        try:  # one simulator for the whole check, not one start per device
            hal.world.open()
        except HardwareError:
            pass  # each device then reports why it cannot connect
    for name, device in hal.devices().items():
        t0 = time.monotonic()
        try:
            device.connect()
            readings = device.read()
            report[name] = {"ok": True, "readings": readings}
        except HardwareError as exc:
            report[name] = {"ok": False, "error": str(exc)}
        finally:
            try:
                device.disconnect()
            except HardwareError as exc:
                report[name] = {"ok": False, "error": f"disconnect failed: {exc}"}
        report[name]["seconds"] = round(time.monotonic() - t0, 3)
    return report


def run_check(args) -> int:
    profile = load_profile(args.profile)
    hal = build_hal(profile)
    try:
        report = check_devices(hal)
    finally:
        hal.disconnect()
    ok = all(r["ok"] for r in report.values())
    if args.json:
        print(json.dumps({"profile": profile.name, "ok": ok, "devices": report}))
    else:
        print(f"profile {profile.name} ({profile.path})")
        for name, r in report.items():
            if r["ok"]:
                detail = ", ".join(f"{k}={v}" for k, v in r["readings"].items())
                print(f"  ok    {name:12s} {detail}")
            else:
                print(f"  FAIL  {name:12s} {r['error']}")
        print("all devices answered" if ok else "some devices failed")
    return 0 if ok else 1
