"""Perception stage: what is on the table, from one RGB-D frame.

``perceive(frame)`` runs the pipeline: ``cloud`` (frame → base-frame points of the table
workspace), ``segment`` (table plane, clusters), ``describe`` (colour, kind, pose, size per
cluster) and returns a :class:`Perception` with :class:`DetectedObject` s. These modules are
plain numpy/scipy; ``behaviour.Perceive`` is the py_trees behaviour that takes a frame from
the HAL's camera and runs the pipeline on it in a worker thread.
"""

from __future__ import annotations

import time

from behaviors.perception.cloud import DEFAULT_WORKSPACE, Workspace, organize
from behaviors.perception.describe import describe_cluster
from behaviors.perception.segment import DEFAULT_CONFIG, SegmentConfig, segment_organized
from behaviors.perception.types import UNKNOWN, DetectedObject, Perception
from hardware.interfaces import RGBDFrame

__all__ = ["UNKNOWN", "DetectedObject", "Perception", "SegmentConfig", "Workspace", "perceive"]


def perceive(frame: RGBDFrame, workspace: Workspace | None = DEFAULT_WORKSPACE,
             config: SegmentConfig = DEFAULT_CONFIG) -> Perception:
    """Objects on the table in ``frame``, the one with the most points first, ids 0, 1, ...
    in that order. Only ``frame`` is used: no simulator state, no memory of earlier frames."""
    t0 = time.perf_counter()
    organized = organize(frame, workspace)
    t1 = time.perf_counter()
    seg = segment_organized(organized, config, workspace)
    t2 = time.perf_counter()
    objects: list[DetectedObject] = []
    rejected = seg.dropped
    if seg.plane is not None:
        frame_axes = seg.plane.frame()
        cloud = seg.objects
        for idx, truncated in zip(seg.clusters, seg.truncated):
            obj = describe_cluster(len(objects), cloud.points[idx], cloud.colors[idx],
                                   cloud.normals[idx], frame_axes, seg.plane.offset, truncated,
                                   frame.stamp_s, seg.color_labels[idx])
            if obj is None:
                rejected += 1
            else:
                objects.append(obj)
    t3 = time.perf_counter()
    plane = None if seg.plane is None else (tuple(float(v) for v in seg.plane.normal),
                                            float(seg.plane.offset))
    timings = {"cloud": (t1 - t0) * 1e3, "segment": (t2 - t1) * 1e3,
               "describe": (t3 - t2) * 1e3}
    return Perception(objects, float(frame.stamp_s), seg.plane is not None, plane, rejected,
                      {k: round(v, 3) for k, v in timings.items()})
