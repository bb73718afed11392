"""The py_trees behaviour of the perception stage: take a fresh frame, find the objects.

``initialise()`` takes the frame and hands the pipeline (the tens of milliseconds of work)
to a worker thread; ``update()`` polls it and never blocks. The frame is taken on the tick
thread by default because the simulated camera renders through an EGL context that is bound
to the thread that first used it (and that loads and closes the world): reading it from
another thread fails with EGL_BAD_ACCESS. A capture costs one render (about 20 ms in the
simulation) and a faulty camera raises within the HAL's ``timeout_s``. With a camera that may
be read from any thread, ``capture_in_worker=True`` moves the capture off the tick thread too.
Every ``Perceive`` in the process shares the one worker thread (``behaviors.work``); in
lockstep the tick runner, not ``update()``, waits for the pipeline before sim time moves on.
"""

from __future__ import annotations

import py_trees
from py_trees.common import Access, Status

from behaviors.perception import perceive
from behaviors.perception.cloud import DEFAULT_WORKSPACE, Workspace
from behaviors.perception.segment import DEFAULT_CONFIG, SegmentConfig
from behaviors.perception.types import Perception
from behaviors.work import BackgroundJob, fails_on_hardware_error, shared_worker
from hardware.interfaces import DeviceFault, HardwareError, RGBDFrame

OBJECTS_KEY = "/perception/objects"
STAMP_KEY = "/perception/stamp"
_shared_worker = shared_worker  # the worker thread every behaviour's background job runs on


@fails_on_hardware_error
class Perceive(py_trees.behaviour.Behaviour):
    """Capture one frame from ``hal.camera``, run the pipeline and write the result.

    Writes ``/perception/objects`` (``list[DetectedObject]``) and ``/perception/stamp`` (the
    frame's stamp, s on the HAL's clock). SUCCESS once the objects are written (also when the
    table is empty: an empty list); FAILURE when the camera faults, no table is in view, the
    pipeline raises, or no result arrives within ``timeout_s``. Every tick sets
    ``feedback_message``. Halting it (INVALID) abandons the running capture: its result is
    dropped, never written.
    """

    def __init__(self, name: str = "Perceive", workspace: Workspace | None = DEFAULT_WORKSPACE,
                 config: SegmentConfig = DEFAULT_CONFIG, timeout_s: float = 5.0,
                 capture_in_worker: bool = False) -> None:
        super().__init__(name)
        self.capture_in_worker = capture_in_worker
        self.workspace = workspace
        self.config = config
        self.timeout_s = timeout_s
        self.blackboard = self.attach_blackboard_client(name=name, namespace="perception")
        self.blackboard.register_key(key="objects", access=Access.WRITE)
        self.blackboard.register_key(key="stamp", access=Access.WRITE)
        self.hal = None
        self._job: BackgroundJob | None = None
        self.last: Perception | None = None  # the last result written, for inspection

    def setup(self, **kwargs) -> None:
        """Takes the HAL (``hal=``)."""
        hal = kwargs.get("hal")
        if hal is None or getattr(hal, "camera", None) is None:
            raise KeyError(f"{self.name}: setup() needs hal=<HAL with a camera>")
        self.hal = hal

    def _run(self, frame: RGBDFrame | None) -> Perception:
        if frame is None:
            frame = self.hal.camera.capture()
        return perceive(frame, self.workspace, self.config)

    def initialise(self) -> None:
        if self.hal is None:
            raise RuntimeError(f"{self.name}: setup(hal=...) was not called")
        self._abandon()
        frame = None
        if not self.capture_in_worker:
            try:
                frame = self.hal.camera.capture()
            except HardwareError as exc:  # reported by update(), like a worker's error
                self._job = BackgroundJob.failed(exc)
                self.feedback_message = "capturing a frame"
                return
        self._job = BackgroundJob(self._run, frame, timeout_s=self.timeout_s)
        self.feedback_message = "capturing a frame" if frame is None else "finding the objects"

    def update(self) -> Status:
        job = self._job
        if job is None:
            self.feedback_message = "not started"
            return Status.FAILURE
        if not job.done():
            waited = job.waited_s
            if waited > self.timeout_s:
                self._abandon()
                self.feedback_message = f"no perception result within {self.timeout_s:.1f} s"
                return Status.FAILURE
            self.feedback_message = f"looking at the table ({waited * 1000:.0f} ms)"
            return Status.RUNNING
        self._job = None
        try:
            result = job.result()
        except DeviceFault as exc:
            self.feedback_message = f"camera fault: {exc}"
            return Status.FAILURE
        except HardwareError as exc:
            self.feedback_message = f"camera error: {exc}"
            return Status.FAILURE
        except Exception as exc:  # noqa: BLE001 - a pipeline bug must fail the stage, not the tree
            self.feedback_message = f"perception failed: {type(exc).__name__}: {exc}"
            return Status.FAILURE
        if not result.table_found:
            self.feedback_message = "no table in view: cannot tell objects from the background"
            return Status.FAILURE
        self.blackboard.objects = list(result.objects)
        self.blackboard.stamp = result.stamp_s
        self.last = result
        ms = result.total_ms
        if not result.objects:
            self.feedback_message = f"the table is empty ({ms:.0f} ms)"
        else:
            names = ", ".join(o.label for o in result.objects)
            n = len(result.objects)
            self.feedback_message = f"{n} object{'s' if n != 1 else ''}: {names} ({ms:.0f} ms)"
        return Status.SUCCESS

    def _abandon(self) -> None:
        if self._job is not None:
            self._job.cancel()  # only stops it if it has not started; else it is ignored
            self._job = None

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID:
            if self._job is not None:
                self.feedback_message = "cancelled"
            self._abandon()

    def shutdown(self) -> None:
        """Tree shutdown: abandon a running capture (the shared thread stays for others)."""
        self._abandon()
