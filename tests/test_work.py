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
