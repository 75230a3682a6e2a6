"""One simulated grasp episode: a randomized scene, the scripted policy with perception (or
the oracle), collision counting and optional video (:mod:`evgrasp.envs.video`)."""

from __future__ import annotations

import time

import mujoco
import numpy as np

from evgrasp.controllers.grasp_policy import GraspPolicy, PolicyConfig
from evgrasp.controllers.ik_controller import IKController
from evgrasp.envs.cameras import mounted_camera
from evgrasp.envs.objects import sample_shape
from evgrasp.envs.observation import observation_poses
from evgrasp.envs.randomization import sample_scene
from evgrasp.envs.rendering import SceneRenderer
from evgrasp.envs.scene import (
    HOME_Q,
    SPONGE_SIZE,
    SceneOptions,
    cube_yaw,
    object_body,
    object_lift,
    object_yaw,
)
from evgrasp.envs.sim_robot import MujocoDepthSource, MujocoEventSource, MujocoRobot
from evgrasp.envs.video import EpisodeVideo
from evgrasp.envs.world import SimScene
from evgrasp.perception.cube_detection import CubePose
from evgrasp.perception.cube_perception import CubePerception
from evgrasp.perception.events import EventEmulator


class OraclePerception:
    """The true cube (or object, given its ``shape``) pose (``--oracle``)."""

    def __init__(self, data: mujoco.MjData, shape=None) -> None:
        self.data, self.shape = data, shape

    def locate(self, counts, window_s, depth, T_base_flange):
        from evgrasp.perception.cube_detection import CubeDetection

        if self.shape is not None and self.shape.kind != "cube":
            from evgrasp.perception.object_detection import ObjectPose

            pos = self.data.body("object").xpos.copy()
            yaw = object_yaw(self.data, self.shape) or 0.0
            return CubeDetection(True, "oracle"), ObjectPose(self.shape, pos, yaw, 1.0)
        pos = self.data.body("cube").xpos.copy()
        return CubeDetection(True, "oracle"), CubePose(pos, cube_yaw(self.data), 1.0)


def sample_options(rng: np.random.Generator, kind: str = "cube",
                   size: tuple[float, float] | None = None) -> SceneOptions:  # fmt: skip
    """An episode's randomized scene with an object of ``kind`` (or ``"random"``): the cube's
    exactly as before; other kinds draw their size first (:func:`sample_shape`) unless
    ``size`` (width, height) [m] is given."""
    if kind == "cube" and size is None:
        return sample_scene(rng, SceneOptions())
    shape = sample_shape(rng, kind, size)
    if shape.kind == "cube":
        return sample_scene(rng, SceneOptions(cube_size=shape.width))
    base = SceneOptions(object=shape.kind, object_size=(shape.width, shape.height))
    return sample_scene(rng, base)


def make_perception(options: SceneOptions, event, depth, unknown: bool = False):
    """The perception for the scene's object: the cube's own, a known object's
    (:class:`ObjectPerception`) or, ``unknown``, the shape-free one."""
    if unknown:
        from evgrasp.perception.unknown_object import UnknownObjectPerception

        return UnknownObjectPerception(event, depth, SPONGE_SIZE[2])
    if options.object == "cube":
        return CubePerception(event, depth, options.cube_size, SPONGE_SIZE[2])
    from evgrasp.perception.object_perception import ObjectPerception

    return ObjectPerception(event, depth, options.shape, SPONGE_SIZE[2])


def _collision_counter(model: mujoco.MjModel):
    """Counts physics steps with a robot geom (pads excepted) touching the table or sponge."""
    env = np.zeros(model.ngeom, bool)
    env[[model.geom("table_top").id, model.geom("sponge").id]] = True
    root = model.body_rootid[model.body("base").id]
    robot = model.body_rootid[model.geom_bodyid] == root
    robot[[model.geom(n).id for n in ("left_pad", "right_pad")]] = False
    state = {"count": 0}
    # Sets of Python ints: a step has a few contacts, and numpy's per-call cost (~25 us, as
    # much as the physics step) would dominate.
    env_ids = frozenset(np.flatnonzero(env).tolist())
    robot_ids = frozenset(np.flatnonzero(robot).tolist())

    def check(m, d) -> None:
        n = d.ncon
        if n == 0:
            return
        for g1, g2 in d.contact.geom[:n].tolist():
            if (g1 in env_ids and g2 in robot_ids) or (g2 in env_ids and g1 in robot_ids):
                state["count"] += 1
                return

    return check, state


class World:
    """One compiled scene and its renderers, reused across episodes (randomized in place)."""

    def __init__(self, options: SceneOptions | None = None) -> None:
        self.scene = SimScene.build(options)
        self.model = self.scene.model
        self.renderer = SceneRenderer(self.model)
        self.observe: list[np.ndarray] | None = None

    def fits(self, options: SceneOptions) -> bool:
        """The compiled scene holds the object of ``options`` (so it can be applied)."""
        o = self.scene.options
        return (o.object, o.cube_size, o.object_size, o.include_cube) == (
            options.object,
            options.cube_size,
            options.object_size,
            options.include_cube,
        )

    def rebuild(self, options: SceneOptions) -> None:
        """Compile the scene for another object (new model, data and renderer)."""
        self.renderer.close()
        self.__init__(options)

    def close(self) -> None:
        self.renderer.close()


def run_episode(seed: int, oracle: bool, window: float, ik: IKController,
                video: EpisodeVideo | None = None, options: SceneOptions | None = None,
                perception_factory=None, world: World | None = None,
                label: str = "", preset="evk1-vga", object: str = "cube",
                unknown: bool = False,
                size: tuple[float, float] | None = None) -> dict:  # fmt: skip
    """One randomized episode; ``perception_factory(model, data, options)`` may replace the
    perception (tests inject failures this way). With a ``world`` the scene is randomized in
    place instead of being rebuilt (a world built for another object is rebuilt in place);
    with a ``video`` (of the world's model) its frames are added, captioned ``label``.
    ``object``: the kind on the sponge (or ``"random"``); ``unknown``: perceive it without
    knowing its kind or size; ``size``: its (width, height) [m] instead of a random one."""

    rng = np.random.default_rng(seed)
    opts = options or sample_options(rng, object, size)
    own = world is None
    world = world or World(opts)
    if not own and not world.fits(opts):
        world.rebuild(opts)
    model, data = world.model, world.scene.data
    if not own:
        world.scene.apply(opts)
    check, collisions = _collision_counter(model)

    def on_step(m, d):
        check(m, d)
        if video is not None:
            video.on_step(m, d)

    robot = MujocoRobot(model, data, on_step=on_step)
    renderer = world.renderer
    em = EventEmulator(preset, seed=int(rng.integers(2**31)))
    events = MujocoEventSource(robot, em, renderer)
    depth = MujocoDepthSource(robot, renderer, rng)
    ev_cam = mounted_camera(model, "event_camera", em.preset.camera)
    dp_cam = mounted_camera(model, "depth_camera")
    if perception_factory is not None:
        perception = perception_factory(model, data, opts)
    elif oracle:
        perception = OraclePerception(data, opts.shape)
    else:
        perception = make_perception(opts, ev_cam, dp_cam, unknown)
    if world.observe is None:
        world.observe = observation_poses(model)
    observe = world.observe
    policy = GraspPolicy(robot, events, depth, perception, ik, observe, HOME_Q,
                         PolicyConfig(window_s=window))  # fmt: skip
    if video is not None:
        video.start_episode(label or f"seed {seed}", policy, data, ev_cam, opts.cube_size)
    t0_wall, t0_sim = time.perf_counter(), data.time
    result = policy.run()
    wall, sim = time.perf_counter() - t0_wall, data.time - t0_sim
    has_object = opts.include_cube and object_body(model) is not None
    lifted = object_lift(model, data) if has_object else -opts.cube_size
    success = bool(result.success and lifted >= 0.1)
    name = opts.object
    out = {"seed": seed, "success": success, "phase": result.phase, "reason": result.reason or
           ("" if success else f"{name} only {lifted * 1e3:.0f} mm above the sponge"),
           "object": name, "object_size": [opts.shape.width, opts.shape.height],
           "sim_seconds": sim, "wall_seconds": wall, "collisions": collisions["count"],
           "tracking_rms_mm": result.tracking_rms_mm,
           "max_joint_step_rad": result.max_joint_step_rad,
           "attempts": result.attempts, "final_q": robot.joint_positions().tolist()}  # fmt: skip
    if video is not None:
        video.end_episode(success, out["reason"])
    if own:
        world.close()
    return out
