"""``evgrasp demo``: randomized grasp episodes with the scripted policy, in MuJoCo.

Per episode: a randomized scene (as in ``evgrasp detect``), the MuJoCo robot / event / depth
implementations of the policy interfaces, the mink IK controller, and the scripted policy.
Success = the cube is lifted >= 0.1 m above the sponge and held for 1 s. ``--oracle`` gives the
policy the true cube pose (debugging only).
"""

from __future__ import annotations

import argparse
import time

import cv2
import mujoco
import numpy as np

from evgrasp.controllers.grasp_policy import GraspPolicy, PolicyConfig
from evgrasp.controllers.ik_controller import IKController
from evgrasp.core.errors import UsageError
from evgrasp.core.files import log
from evgrasp.core.progress import Progress
from evgrasp.detect_job import annotate
from evgrasp.envs.cameras import mounted_camera
from evgrasp.envs.observation import observation_poses
from evgrasp.envs.randomization import sample_scene
from evgrasp.envs.rendering import SceneRenderer
from evgrasp.envs.scene import (
    HOME_Q,
    SPONGE_SIZE,
    SceneOptions,
    cube_lift,
)
from evgrasp.envs.sim_robot import MujocoDepthSource, MujocoEventSource, MujocoRobot
from evgrasp.envs.world import SimScene
from evgrasp.perception.cube_detection import CubePose
from evgrasp.perception.cube_perception import CubePerception
from evgrasp.perception.events import EventEmulator


class OraclePerception:
    """The true cube pose (``--oracle``)."""

    def __init__(self, data: mujoco.MjData) -> None:
        self.data = data

    def locate(self, counts, window_s, depth, T_base_flange):
        from evgrasp.detect_job import true_yaw
        from evgrasp.perception.cube_detection import CubeDetection

        pos = self.data.body("cube").xpos.copy()
        return CubeDetection(True, "oracle"), CubePose(pos, true_yaw(self.data), 1.0)


class Recorder:
    """External view with the latest event frame as an inset, every ``every`` physics steps."""

    def __init__(self, model: mujoco.MjModel, every: int = 20) -> None:
        self.r = mujoco.Renderer(model, 480, 640)
        self.cam = mujoco.MjvCamera()
        self.cam.lookat[:] = [0.0, 0.45, 0.15]
        self.cam.distance, self.cam.azimuth, self.cam.elevation = 1.3, 140.0, -25.0
        self.every, self.n, self.frames = every, 0, []
        self.inset: np.ndarray | None = None

    def __call__(self, model, data) -> None:
        self.n += 1
        if self.n % self.every:
            return
        self.r.update_scene(data, self.cam)
        img = self.r.render().copy()
        if self.inset is not None:
            small = cv2.resize(self.inset, (213, 160))
            img[8 : 8 + 160, 640 - 221 : 640 - 8] = small
        self.frames.append(img)

    def close(self) -> None:
        self.r.close()


def _collision_counter(model: mujoco.MjModel):
    """Counts physics steps with a robot geom (pads excepted) touching the table or sponge."""
    env = np.zeros(model.ngeom, bool)
    env[[model.geom("table_top").id, model.geom("sponge").id]] = True
    root = model.body_rootid[model.body("base").id]
    robot = model.body_rootid[model.geom_bodyid] == root
    robot[[model.geom(n).id for n in ("left_pad", "right_pad")]] = False
    state = {"count": 0}

    def check(m, d) -> None:
        if d.ncon == 0:
            return
        g = d.contact.geom[: d.ncon]
        hit = (env[g[:, 0]] & robot[g[:, 1]]) | (env[g[:, 1]] & robot[g[:, 0]])
        if hit.any():
            state["count"] += 1

    return check, state


class World:
    """One compiled scene and its renderers, reused across episodes (randomized in place)."""

    def __init__(self, options: SceneOptions | None = None) -> None:
        self.scene = SimScene.build(options)
        self.model = self.scene.model
        self.renderer = SceneRenderer(self.model)
        self.observe: list[np.ndarray] | None = None

    def close(self) -> None:
        self.renderer.close()


def run_episode(seed: int, oracle: bool, window: float, ik: IKController,
                record: bool = False, options: SceneOptions | None = None,
                perception_factory=None, world: World | None = None) -> dict:  # fmt: skip
    """One randomized episode; ``perception_factory(model, data, options)`` may replace the
    perception (tests inject failures this way). With a ``world`` the scene is randomized in
    place instead of being rebuilt."""

    rng = np.random.default_rng(seed)
    opts = options or sample_scene(rng, SceneOptions())
    own = world is None
    world = world or World(opts)
    model, data = world.model, world.scene.data
    if not own:
        world.scene.apply(opts)
    check, collisions = _collision_counter(model)
    recorder = Recorder(model) if record else None

    def on_step(m, d):
        check(m, d)
        if recorder is not None:
            recorder(m, d)

    robot = MujocoRobot(model, data, on_step=on_step)
    renderer = world.renderer
    em = EventEmulator(seed=int(rng.integers(2**31)))
    events = MujocoEventSource(robot, em, renderer)
    depth = MujocoDepthSource(robot, renderer, rng)
    ev_cam = mounted_camera(model, "event_camera", em.preset.camera)
    dp_cam = mounted_camera(model, "depth_camera")
    if perception_factory is not None:
        perception = perception_factory(model, data, opts)
    elif oracle:
        perception = OraclePerception(data)
    else:
        perception = CubePerception(ev_cam, dp_cam, opts.cube_size, SPONGE_SIZE[2])
    if world.observe is None:
        world.observe = observation_poses(model)
    observe = world.observe
    policy = GraspPolicy(robot, events, depth, perception, ik, observe, HOME_Q,
                         PolicyConfig(window_s=window))  # fmt: skip
    t0_wall, t0_sim = time.perf_counter(), data.time
    result = policy.run()
    wall, sim = time.perf_counter() - t0_wall, data.time - t0_sim
    lifted = cube_lift(model, data) if opts.include_cube else -opts.cube_size
    success = bool(result.success and lifted >= 0.1)
    out = {"seed": seed, "success": success, "phase": result.phase, "reason": result.reason or
           ("" if success else f"cube only {lifted * 1e3:.0f} mm above the sponge"),
           "sim_seconds": sim, "wall_seconds": wall, "collisions": collisions["count"],
           "tracking_rms_mm": result.tracking_rms_mm,
           "max_joint_step_rad": result.max_joint_step_rad,
           "attempts": result.attempts, "final_q": robot.joint_positions().tolist()}  # fmt: skip
    if recorder is not None:
        if getattr(policy, "last_counts", None) is not None:
            recorder.inset = annotate(policy.last_counts, policy.last_detection)
        out["_frames"] = recorder.frames
        recorder.close()
    if own:
        world.close()
    return out


def write_video(path: str, frames: list[np.ndarray], fps: int = 25) -> None:
    from evgrasp.core.files import atomic_path

    if not frames:
        return
    h, w = frames[0].shape[:2]
    with atomic_path(path, ".mp4") as tmp:
        vw = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
        if not vw.isOpened():
            raise OSError(f"cannot open a video writer for {path}")
        for f in frames:
            vw.write(f[..., ::-1])
        vw.release()


def cmd_demo(args: argparse.Namespace) -> dict:
    if args.episodes < 1:
        raise UsageError(f"--episodes must be >= 1, got {args.episodes}")
    ik = IKController()
    world = World()
    results, frames = [], []
    t0 = time.perf_counter()
    with Progress(args.episodes, "demo", enabled=not args.quiet) as bar:
        for k in range(args.episodes):
            r = run_episode(args.seed + k, args.oracle, args.accumulate, ik, world=world,
                            record=bool(args.video) and k < args.video_episodes)  # fmt: skip
            frames += r.pop("_frames", [])
            results.append(r)
            bar.update(1)
    world.close()
    if args.video:
        write_video(args.video, frames)
    succ = sum(r["success"] for r in results)
    out = {
        "episodes": len(results),
        "successes": succ,
        "success_rate": succ / len(results),
        "failures": [
            {"seed": r["seed"], "phase": r["phase"], "reason": r["reason"]}
            for r in results
            if not r["success"]
        ],
        "sim_seconds": float(sum(r["sim_seconds"] for r in results)),
        "wall_seconds": float(time.perf_counter() - t0),
        "collisions": int(sum(r["collisions"] for r in results)),
        "tracking_rms_mm": float(np.mean([r["tracking_rms_mm"] for r in results])),
        "max_joint_step_rad": float(max(r["max_joint_step_rad"] for r in results)),
        "ik_solve_ms_median": float(np.median(ik.solve_times) * 1e3) if ik.solve_times else None,
        "oracle": bool(args.oracle),
    }
    if args.video:
        out["video"] = args.video
    if not args.json:
        print(f"{succ}/{len(results)} grasps succeeded; {out['collisions']} collisions; "
              f"sim {out['sim_seconds']:.0f} s in {out['wall_seconds']:.0f} s wall")  # fmt: skip
        for f in out["failures"]:
            print(f"  seed {f['seed']}: {f['phase']}: {f['reason']}")
    log(f"demo: {out['sim_seconds'] / max(out['wall_seconds'], 1e-9):.1f}x real time")
    return out
