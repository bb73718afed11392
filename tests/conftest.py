"""Shared fixtures: HALs built from the real profiles. Their clock is sim time: stepped in
lockstep on the MuJoCo backend; on franka_sim, franky-sim paces itself and ``hal.advance``
waits for its clock."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
# Tests talk to twins on loopback and never to a lab: our drivers refuse other addresses and
# an audit hook refuses any other connection of this process (children inherit the mode).
os.environ["HANDOVER_LOOPBACK_ONLY"] = "1"
from hardware import netguard  # noqa: E402

netguard.install_guard()


# The franky-sim tests `make test` runs: connect and check every device, the contact-force
# guard, a starved control loop, a device that stops answering and the e-stop scenario.
# `make test-twins` runs them all (the whole hand-over, 70 s in real time, a paused motion,
# speed caps ... too); CI runs both.
QUICK_TWIN_TESTS = (
    "test_franka_sim_profile_hw_check_reads_arm_hand_and_netft",
    "test_a_control_loop_that_misses_its_deadlines_stops_the_arm_like_an_fr3",
    "test_the_contact_force_guard_stops_the_arm_within_a_tick[franka]",
    "test_a_device_that_stops_answering_raises_device_fault_in_bounded_time[arm-franka]",
    "test_acceptance_scenario_outcome[estop-franka_sim]",
)


def starts_franky_sim(item) -> bool:
    """Marked ``franky_sim``, or parametrized on the franka backend or the franka_sim profile."""
    if item.get_closest_marker("franky_sim"):
        return True
    callspec = getattr(item, "callspec", None)
    return callspec is not None and any(
        v in ("franka", "franka_sim") for v in callspec.params.values())


def pytest_collection_modifyitems(items):
    """franky-sim paces itself in real time: on a starved machine its 1 kHz loop lags and a
    motion or a hand-over misses its timing. The tests that run it are marked ``franky_sim``
    (``make test`` runs them first, alone and one at a time: beside the rest of the suite on 2
    cores they starve) and get one rerun; a second failure fails the run, and every rerun is
    listed (-rR). Those beyond QUICK_TWIN_TESTS are also ``slow``: ``make test-twins``."""
    for item in items:
        if starts_franky_sim(item):
            item.add_marker(pytest.mark.flaky(reruns=1))
            item.add_marker(pytest.mark.xdist_group("franky-sim"))
            item.add_marker(pytest.mark.franky_sim)
            if item.name not in QUICK_TWIN_TESTS:
                item.add_marker(pytest.mark.slow)


@pytest.fixture(autouse=True)
def stays_on_loopback():
    """A refused attempt to leave the machine fails the test that made it, even where a
    library swallowed the error (tests/test_loopback.py forgets the ones it provokes)."""
    before = len(netguard.refusals)
    yield
    refused = netguard.refusals[before:]
    if refused:
        del netguard.refusals[before:]
        pytest.fail(f"loopback-only: refused {len(refused)} attempt(s) to leave 127.0.0.0/8: "
                    f"{refused[:5]}", pytrace=False)


def pytest_sessionfinish(session, exitstatus):
    """Refusals outside any test (collection, a module's set-up) fail the run too."""
    if netguard.refusals:
        print(f"\nloopback-only: refused {len(netguard.refusals)} attempt(s) to leave "
              f"127.0.0.0/8: {netguard.refusals[:5]}")
        session.exitstatus = 1

REPO = Path(__file__).resolve().parents[1]
# ../shared beside the checkout when it is there; otherwise the copies kept in the repo
# (scenarios/ mirrors ../shared/scenarios, checked by test_scenario_files)
SHARED = REPO.parent / "shared" if (REPO.parent / "shared" / "scenarios").is_dir() else REPO


def wait_for(predicate, timeout_s: float = 1.0, poll_s: float = 0.002) -> bool:
    """Wait (wall time) until ``predicate()`` holds or ``timeout_s`` passed."""
    import time

    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(poll_s)
    return predicate()


def wait_until(hal, predicate, timeout_s: float, step_s: float = 0.01) -> bool:
    """Advance sim time until ``predicate()`` holds or ``timeout_s`` of sim time passed."""
    t0 = hal.now()
    while hal.now() - t0 < timeout_s:
        if predicate():
            return True
        hal.advance(step_s)
    return predicate()


def franka_sim_profile(directory: Path) -> str:
    """profiles/franka_sim.yaml moved to a free loopback address of its own, so that runs in
    parallel (or a console on the real profile) never meet on ports 1337/1338/49152."""
    import yaml

    from hardware.franka.sim import free_loopback_host
    from hardware.profile import PROFILES_DIR

    text = (PROFILES_DIR / "franka_sim.yaml").read_text()
    data = yaml.safe_load(text.replace("127.42.0.1", free_loopback_host()))
    path = directory / "franka_sim_test.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


def lab_profile_on_loopback(directory: Path) -> str:
    """The lab template filled in with loopback addresses where nothing listens: a lab
    whose devices are all absent, without a packet leaving the machine."""
    import yaml

    from hardware.franka.sim import free_loopback_host
    from hardware.profile import PROFILES_DIR

    import numpy as np

    from hardware.camera_calibration import CameraCalibration, save

    data = yaml.safe_load((PROFILES_DIR / "lab_franka_netft.yaml").read_text())
    data["devices"]["arm"]["host"] = free_loopback_host()
    data["devices"]["ft_sensor"]["address"] = free_loopback_host()
    cameras = {"camera": data["devices"]["camera"],
               "human": data["devices"]["human"]["person_camera"]}
    for i, (name, camera) in enumerate(cameras.items()):
        camera["serial"] = f"00000000000{i + 1}"  # no such camera on this machine
        camera["calibration"] = str(save(CameraCalibration(name, "eye_to_hand", np.eye(4)),
                                         directory / f"{name}.json"))
    del data["devices"]["speech_in"]  # the microphone has tests of its own
    path = directory / "lab_on_loopback.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


@pytest.fixture
def make_hal(tmp_path):
    """Build and connect a HAL for a backend; everything is disconnected afterwards."""
    from hardware.hal import build_hal
    from hardware.profile import load_profile

    made = []

    def make(backend: str = "mujoco", objects=(), human=None, seed: int = 0):
        from hardware.mujoco.human import HumanConfig
        from hardware.mujoco.scene import SceneSpec

        profile = {"mujoco": "sim"}.get(backend) or franka_sim_profile(tmp_path)
        hal = build_hal(load_profile(profile), scene=SceneSpec(objects=tuple(objects)),
                        human=human or HumanConfig(), seed=seed)
        made.append(hal)
        hal.connect()
        return hal

    yield make
    for hal in made:
        hal.disconnect()
