"""Work that behaviours hand off so that a tick never blocks, and a guard that turns hardware
errors into FAILURE.

``BackgroundJob``: a behaviour starts one in ``initialise()`` (or ``update()``) and polls
``done()`` from ``update()``; every job runs on the one worker thread of the process. Jobs
not yet done are listed in a registry that the tick runner sees: in lockstep (scripted runs,
``hal.lockstep``) the runner calls ``wait_for_background_work(hal)`` after each tick and
before it advances sim time, so a job's result is there on the next tick in every run with
the same seed, however fast the CPU. ``update()`` itself never waits.

``fails_on_hardware_error``: a class decorator for behaviours that call the HAL. A
``HardwareError`` raised in ``initialise``, ``update`` or ``terminate`` never escapes
``tick()``: the behaviour ends in FAILURE with feedback naming the device.
"""

from __future__ import annotations

import concurrent.futures
import functools
import threading
import time
from collections.abc import Callable
from typing import Any

from py_trees.common import Status

from hardware.interfaces import Device, HardwareError

DEFAULT_JOB_TIMEOUT_S = 30.0  # how long a lockstep runner waits at most for a job

_pool: concurrent.futures.ThreadPoolExecutor | None = None
_lock = threading.Lock()
_outstanding: set[BackgroundJob] = set()


def shared_worker() -> concurrent.futures.ThreadPoolExecutor:
    """The one worker thread of the process (perception, planning), started on first use."""
    global _pool
    with _lock:
        if _pool is None:
            _pool = concurrent.futures.ThreadPoolExecutor(max_workers=1,
                                                          thread_name_prefix="behaviour-work")
        return _pool


class BackgroundJob:
    """``fn(*args)`` on the shared worker; ``done()`` and ``result()`` to poll it."""

    def __init__(self, fn: Callable[..., Any] | None, *args: Any,
                 timeout_s: float = DEFAULT_JOB_TIMEOUT_S) -> None:
        self.timeout_s = timeout_s
        self.started = time.monotonic()
        if fn is None:  # a job that is already over (see ``failed``)
            self._future: concurrent.futures.Future = concurrent.futures.Future()
            return
        self._future = shared_worker().submit(fn, *args)
        with _lock:
            _outstanding.add(self)
        self._future.add_done_callback(lambda _: self._forget())

    @classmethod
    def failed(cls, exc: BaseException) -> BackgroundJob:
        """A job that raised ``exc`` before it could start (reported like a worker's error)."""
        job = cls(None)
        job._future.set_exception(exc)
        return job

    @property
    def waited_s(self) -> float:
        return time.monotonic() - self.started

    @property
    def overdue(self) -> bool:
        return not self.done() and self.waited_s > self.timeout_s

    def done(self) -> bool:
        return self._future.done()

    def result(self) -> Any:
        """The job's return value; re-raises what it raised. Call once ``done()``."""
        return self._future.result(timeout=0)

    def cancel(self) -> None:
        """Abandon it: its result is never read (a running job finishes, ignored)."""
        self._future.cancel()
        self._forget()

    def _forget(self) -> None:
        with _lock:
            _outstanding.discard(self)

    def _wait(self) -> None:
        left = self.timeout_s - self.waited_s
        if left > 0:
            concurrent.futures.wait([self._future], timeout=left)


def outstanding_jobs() -> list[BackgroundJob]:
    with _lock:
        return list(_outstanding)


def wait_for_background_work(hal: Any = None) -> None:
    """Lockstep only (``hal.lockstep``; always when ``hal`` is None): block until every
    outstanding job is done or past its own timeout. The runner calls it between a tick and
    advancing sim time."""
    if hal is not None and not getattr(hal, "lockstep", False):
        return
    for job in outstanding_jobs():
        job._wait()


# ---------------------------------------------------------------- hardware errors


def device_name(exc: BaseException) -> str:
    """The device that raised ``exc``: the innermost ``Device`` method in its traceback, else
    the message's ``name:`` prefix, else "a device"."""
    name = None
    tb = exc.__traceback__
    while tb is not None:
        owner = tb.tb_frame.f_locals.get("self")
        if isinstance(owner, Device):
            name = getattr(owner, "name", None) or type(owner).__name__
        tb = tb.tb_next
    if name:
        return name
    head, sep, _ = str(exc).partition(":")
    return head if sep and head.replace("_", "").isalnum() else "a device"


def hardware_feedback(exc: HardwareError) -> str:
    """``"<device>: <kind>: <message>"`` without naming the device twice."""
    device, text = device_name(exc), str(exc) or type(exc).__name__
    kind = "fault" if "Fault" in type(exc).__name__ else "error"
    if text.startswith(f"{device}:"):
        text = text[len(device) + 1:].lstrip()
    return f"{device} {kind}: {text}"


def fails_on_hardware_error(cls: type) -> type:
    """Class decorator: a ``HardwareError`` from ``initialise``/``update``/``terminate`` makes
    the behaviour FAILURE (feedback names the device) instead of escaping ``tick()``. What a
    behaviour catches itself is untouched."""
    initialise, update, terminate = cls.initialise, cls.update, cls.terminate

    @functools.wraps(initialise)
    def guarded_initialise(self) -> None:
        self.hardware_error = None
        try:
            initialise(self)
        except HardwareError as exc:
            self.hardware_error = exc
            self.feedback_message = hardware_feedback(exc)

    @functools.wraps(update)
    def guarded_update(self) -> Status:
        if getattr(self, "hardware_error", None) is not None:
            self.feedback_message = hardware_feedback(self.hardware_error)
            return Status.FAILURE
        try:
            return update(self)
        except HardwareError as exc:
            self.hardware_error = exc
            self.feedback_message = hardware_feedback(exc)
            return Status.FAILURE

    @functools.wraps(terminate)
    def guarded_terminate(self, new_status: Status) -> None:
        try:
            terminate(self, new_status)
        except HardwareError as exc:
            self.feedback_message = hardware_feedback(exc)

    cls.initialise, cls.update, cls.terminate = (guarded_initialise, guarded_update,
                                                 guarded_terminate)
    return cls
