"""behaviors.work: background jobs the lockstep runner waits for, and the hardware-error guard."""

from __future__ import annotations

import threading
import time
from types import SimpleNamespace

import py_trees
from py_trees.common import Status

from behaviors.work import (
    BackgroundJob,
    fails_on_hardware_error,
    outstanding_jobs,
    wait_for_background_work,
)
from hardware.interfaces import DeviceFault


def test_a_job_is_polled_and_the_lockstep_runner_waits_for_it():
    gate = threading.Event()
    job = BackgroundJob(lambda: gate.wait(5.0) and 42, timeout_s=5.0)
    assert not job.done() and job in outstanding_jobs()
    wait_for_background_work(SimpleNamespace(lockstep=False))  # real time: returns at once
    assert not job.done()
    threading.Timer(0.05, gate.set).start()
    wait_for_background_work(SimpleNamespace(lockstep=True))
    assert job.done() and job.result() == 42
    assert job not in outstanding_jobs()


def test_the_runner_waits_no_longer_than_a_jobs_timeout():
    gate = threading.Event()
    job = BackgroundJob(gate.wait, 2.0, timeout_s=0.1)
    t0 = time.monotonic()
    wait_for_background_work()
    assert time.monotonic() - t0 < 1.0 and job.overdue
    job.cancel()
    assert job not in outstanding_jobs()
    gate.set()




@fails_on_hardware_error
class Asks(py_trees.behaviour.Behaviour):
    def __init__(self, where: str) -> None:
        super().__init__("asks")
        self.where = where

    def initialise(self) -> None:
        if self.where == "initialise":
            raise DeviceFault("gripper: no answer")

    def update(self) -> Status:
        if self.where == "update":
            raise DeviceFault("no answer for 0.5 s")
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        if self.where == "terminate" and new_status == Status.INVALID:
            raise DeviceFault("arm: gone")


def test_a_hardware_error_becomes_failure_naming_the_device():
    b = Asks("initialise")
    b.tick_once()
    assert b.status == Status.FAILURE and b.feedback_message == "gripper fault: no answer"
    b = Asks("update")
    b.tick_once()
    assert b.status == Status.FAILURE
    assert b.feedback_message == "a device fault: no answer for 0.5 s"
    b = Asks("terminate")
    b.tick_once()
    assert b.status == Status.RUNNING
    b.stop(Status.INVALID)  # does not raise
    assert b.feedback_message == "arm fault: gone"


class DeadDevice:
    """A device that stopped answering: every call raises ``DeviceFault``."""

    def __init__(self, name: str) -> None:
        self.name = name

    def __getattr__(self, attr: str):
        def call(*args, **kwargs):
            raise DeviceFault(f"{self.name}: no answer for 0.5 s")
        return call


def dead_hal():
    from hardware.hal import HAL
    from hardware.profile import load_profile

    names = ("arm", "gripper", "ft_sensor", "camera", "human", "speech_in", "speech_out")
    return HAL(load_profile("sim"), **{n: DeadDevice(n) for n in names})


# on an empty blackboard: nothing pressed; no attempt under way, so nothing to put down
SUCCEED_WITHOUT_A_DEVICE = {"EmergencyStop", "NothingToPutDown", "MakeWay"}
CALL_A_DEVICE_FIRST = {"ContactForceLimit", "SpeedAndSeparation", "Perceive", "Listen", "Say",
                       "MoveArm", "ComputeHandoverPose", "HandOver", "TakenHold", "OpenGripper",
                       "HoldingSomething"}


def test_no_behaviour_of_the_registry_lets_a_dead_device_escape_tick():
    """Every behaviour a tree file can name, set up on devices that no longer answer: each
    tick ends in a status, never an exception, and one that needs a device fails naming it."""
    from behaviors.registry import REGISTRY, REQUIRED
    from behaviors.safety.behaviour import safety_board

    required = {("MoveArm", "target"): "home", ("Say", "text"): "hello"}
    for spec in REGISTRY.values():
        py_trees.blackboard.Blackboard.clear()
        safety_board()
        given = {p.name: required[(spec.id, p.name)] for p in spec.params
                 if (spec.id, p.name) in required or p.default is REQUIRED}
        behaviour = spec.build(spec.id, given)
        behaviour.setup(hal=dead_hal(), tick_period_s=0.02)
        deadline = time.monotonic() + 3.0  # HandOver first settles (wall clock: no sim here)
        behaviour.tick_once()
        while behaviour.status == Status.RUNNING and time.monotonic() < deadline:
            time.sleep(0.01)
            behaviour.tick_once()
        if spec.id in SUCCEED_WITHOUT_A_DEVICE:
            assert behaviour.status == Status.SUCCESS, spec.id
            continue
        assert behaviour.status == Status.FAILURE, spec.id
        if spec.id in CALL_A_DEVICE_FIRST:
            assert "no answer" in behaviour.feedback_message, (spec.id, behaviour.feedback_message)
        else:  # on an empty blackboard they stop before any device, saying what is missing
            assert behaviour.feedback_message, spec.id
