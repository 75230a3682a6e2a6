"""``evgrasp detect --sim --object KIND``: randomized detection trials of any object kind.

As ``evgrasp detect --sim`` for the cube (:mod:`evgrasp.jobs.detect`), with the object's kind
and size drawn per trial (:func:`~evgrasp.envs.objects.sample_shape`; ``random`` draws the kind
too) and the known-object perception (:class:`ObjectPerception`; the cube keeps its own).
``--object unknown`` observes each trial from both observation poses and reports the unknown
perception's footprint (centre error in x, y) instead of a pose; its kind is ``random``.
Same JSON keys as the cube's: ``detection_rate``, ``position_error_mm``, ``yaw_error_deg`` (over
the kinds that have a yaw), ``false_positives``; plus ``per_kind``.
"""

from __future__ import annotations

import math
import time
from collections import defaultdict
from dataclasses import replace
from pathlib import Path

import numpy as np

from evgrasp.core.files import write_png
from evgrasp.core.progress import Progress
from evgrasp.envs.cameras import camera_intrinsics, camera_pose_world
from evgrasp.envs.episode import make_perception, sample_options
from evgrasp.envs.observation import observation_poses, servo_to
from evgrasp.envs.rendering import SceneRenderer
from evgrasp.envs.scene import object_body, object_yaw
from evgrasp.envs.world import SimScene
from evgrasp.jobs.detection_summary import detection_summary, error_stats
from evgrasp.perception.detection_image import annotate
from evgrasp.perception.events import EventEmulator


def yaw_error_deg(a: float, b: float, period: float) -> float:
    """Smallest angle between two yaws [rad] modulo ``period``, in [deg]."""
    d = (a - b) % period
    return math.degrees(min(d, period - d))


def _observe(model, data, renderer, em, rng, q, window):
    servo_to(model, data, q)
    rad = renderer.radiance(data)
    depth = renderer.depth(data, rng)
    em.reset(rad)
    counts = em.accumulate_static(rad, window)
    T_cam = camera_pose_world(model, data, "event_camera")
    T_depth = camera_pose_world(model, data, "depth_camera")
    return counts, depth, T_cam, T_depth


def run_object_sim(kind: str, trials: int, seed: int, window: float, empty_trials: int = 20,
                   save_images: Path | None = None, quiet: bool = False,
                   preset="evk1-vga", unknown: bool = False,
                   size: tuple[float, float] | None = None) -> dict:  # fmt: skip
    """``trials`` randomized scenes with an object of ``kind`` (or ``random`` / ``unknown``)
    plus ``empty_trials`` scenes without one; see the module docstring. ``unknown``: perceive
    ``kind`` as an unknown object; ``size``: fixed (width, height) [m]."""
    label = "unknown" if unknown and kind == "random" else kind
    kind, unknown = ("random", True) if kind == "unknown" else (kind, unknown)
    rng = np.random.default_rng(seed)
    pos_err, yaw_err, failures, times, per_trial = [], [], [], [], []
    by_kind: dict[str, dict] = defaultdict(lambda: {"trials": 0, "detected": 0, "errors": []})
    detected = false_pos = 0
    with Progress(trials + empty_trials, "detect", enabled=not quiet) as bar:
        for k in range(trials + empty_trials):
            with_obj = k < trials
            opts = sample_options(rng, kind, size)
            if not with_obj:
                opts = replace(opts, include_cube=False)
            scene = SimScene.build(opts)
            model, data = scene.model, scene.data
            renderer = SceneRenderer(model)
            em = EventEmulator(preset, seed=int(rng.integers(2**31)))
            event = em.preset.camera.with_pose(np.eye(4))
            poses = observation_poses(model)[: 2 if unknown else 1]
            t0 = time.perf_counter()
            perception = None
            for q in poses:
                counts, depth, T_cam, T_depth = _observe(model, data, renderer, em, rng, q,
                                                         window)  # fmt: skip
                # The cameras relative to the event camera (the "flange" here is the camera).
                dcam = camera_intrinsics(model, "depth_camera").with_pose(
                    np.linalg.inv(T_cam) @ T_depth
                )
                if perception is None:
                    perception = make_perception(opts, event, dcam, unknown)
                det, pose = perception.locate(counts, window, depth, T_cam)
            times.append(time.perf_counter() - t0)
            renderer.close()
            name = opts.object
            stats = by_kind[name]
            if with_obj:
                stats["trials"] += 1
                truth = data.body(object_body(model)).xpos.copy()
                if pose is not None:
                    detected += 1
                    stats["detected"] += 1
                    diff = pose.position - truth
                    err = float(np.linalg.norm(diff[:2] if unknown else diff) * 1e3)
                    pos_err.append(err)
                    stats["errors"].append(err)
                    entry = {"trial": k, "object": name, "error_mm": err,
                             "iou": float(pose.iou)}  # fmt: skip
                    period = opts.shape.yaw_period
                    if not unknown and period is not None:
                        truth_yaw = object_yaw(data, opts.shape)
                        yaw_err.append(yaw_error_deg(pose.yaw, truth_yaw, period))
                        entry["yaw_error_deg"] = yaw_err[-1]
                    if unknown:
                        entry["height_error_mm"] = (pose.height - opts.shape.height_z) * 1e3
                        entry["width_mm"] = pose.width * 1e3
                    per_trial.append(entry)
                else:
                    failures.append({"trial": k, "object": name, "reason": det.reason})
            elif pose is not None:
                false_pos += 1
            if save_images is not None:
                text = (
                    name
                    if not with_obj
                    else (
                        f"{name}: {pos_err[-1]:.1f} mm"
                        if pose is not None
                        else f"{name}: {det.reason}"
                    )
                )
                img = annotate(counts, det, text if with_obj else "empty", outline=True)
                write_png(save_images / f"trial_{k:03d}.png", img)
            bar.update(1)
    per_kind = {
        name: {
            "trials": s["trials"],
            "detected": s["detected"],
            "detection_rate": s["detected"] / s["trials"] if s["trials"] else None,
            "position_error_mm": error_stats(s["errors"]),
        }
        for name, s in sorted(by_kind.items())
        if s["trials"]
    }
    summary = detection_summary(trials, detected, pos_err, yaw_err, false_pos, empty_trials,
                                window, failures, times, "ground_truth", per_trial)  # fmt: skip
    return {"object": label, "unknown": unknown, **summary, "per_kind": per_kind}
