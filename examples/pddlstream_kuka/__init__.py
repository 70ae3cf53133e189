"""pddlstream_kuka: PDDLStream's pybullet kuka example (a Kuka iiwa cleans and cooks a block), ported.

A port, not a rewrite: ``DOMAIN_PDDL`` and ``STREAM_PDDL`` are the checkout's ``examples/pybullet/kuka``
files, unchanged; the world is run.py's ``load_world()`` in pybullet DIRECT (one per worker); ``STREAMS``
is the stream map of run.py's ``pddlstream_from_problem`` over ss-pybullet's kuka_primitives and the tamp
example's tests, with ``domains.pddlstream``'s wrappers where run.py has PDDLStream's; ``PROBLEMS`` has
run.py's problem (``kitchen``: its ``load_world()`` and ``pddlstream_from_problem``'s ``(init, goal)``).
The checkout (``$ETAMP_PDDLSTREAM_HOME``, see examples/pddlstream_checkout.py) must hold ss-pybullet in
``examples/pybullet/utils`` (its submodule, with motion-planners in ``motion``).

PDDLStream passes its values between its streams as Python objects (``BodyPose``, ``BodyGrasp``,
``BodyConf``, ``Command``); here values travel as JSON between processes, so :class:`Codec` turns those
objects into plain data and back around each of run.py's functions (the functions themselves unchanged).

    etamp plan --package examples.pddlstream_kuka --problem-name kitchen
"""

from __future__ import annotations

import collections
import collections.abc
import contextlib
import importlib
import sys
from typing import Any

from domains.pddlstream import Problem, from_fn, from_gen_fn, from_test
from examples.pddlstream_checkout import example_file, example_module

for _name in collections.abc.__all__:  # motion-planners uses collections.Mapping (gone since Python 3.10)
    if not hasattr(collections, _name):
        setattr(collections, _name, getattr(collections.abc, _name))

EXAMPLE = "pybullet.kuka"
run = example_module(EXAMPLE, "run")  # imports kuka_primitives, pybullet_tools.utils, tamp.streams
kp = importlib.import_module("examples.pybullet.utils.pybullet_tools.kuka_primitives")
tamp_streams = importlib.import_module("examples.pybullet.tamp.streams")
utils = importlib.import_module("examples.pybullet.utils.pybullet_tools.utils")
negate_test = __import__("pddlstream.utils", fromlist=["negate_test"]).negate_test

DOMAIN_PDDL = example_file(EXAMPLE, "domain.pddl")
STREAM_PDDL = example_file(EXAMPLE, "stream.pddl")
TELEPORT = False  # run.py's teleport=args.teleport default


class Codec:
    """kuka_primitives' objects <-> JSON-able data (bodies are pybullet ids, the same in every world loaded
    by run.py's load_world)."""

    def encode(self, x: Any, memo: dict[int, Any] | None = None) -> Any:
        memo = {} if memo is None else memo
        if id(x) in memo:
            return memo[id(x)]
        out: Any
        if isinstance(x, kp.BodyPose):
            out = {"pose": _pose(x.pose), "body": x.body}
        elif isinstance(x, kp.BodyGrasp):
            out = {
                "grasp": _pose(x.grasp_pose),
                "approach": _pose(x.approach_pose),
                "body": x.body,
                "robot": x.robot,
                "link": x.link,
            }
        elif isinstance(x, kp.BodyConf):
            out = {"conf": [float(v) for v in x.configuration], "body": x.body, "joints": list(x.joints)}
        elif isinstance(x, kp.Command):
            out = {"command": [self.encode(p, memo) for p in x.body_paths]}
        elif isinstance(x, kp.BodyPath):
            out = {
                "path": [[float(v) for v in q] for q in x.path],
                "body": x.body,
                "joints": list(x.joints),
                "attachments": [self.encode(a, memo) for a in x.attachments],
            }
        elif isinstance(x, kp.ApplyForce):
            out = {"force": type(x).__name__, "body": x.body, "robot": x.robot, "link": x.link}
        elif isinstance(x, tuple | list):
            out = [self.encode(v, memo) for v in x]
        else:
            out = x
        memo[id(x)] = out
        return out

    def decode(self, x: Any) -> Any:
        if isinstance(x, list):
            return [self.decode(v) for v in x]
        if not isinstance(x, dict):
            return x
        if "pose" in x:
            return kp.BodyPose(x["body"], _tuple_pose(x["pose"]))
        if "grasp" in x:
            return kp.BodyGrasp(
                x["body"], _tuple_pose(x["grasp"]), _tuple_pose(x["approach"]), x["robot"], x["link"]
            )
        if "conf" in x:
            return kp.BodyConf(x["body"], tuple(x["conf"]), tuple(x["joints"]))
        if "command" in x:
            return kp.Command([self.decode(p) for p in x["command"]])
        if "path" in x:
            return kp.BodyPath(
                x["body"],
                [tuple(q) for q in x["path"]],
                tuple(x["joints"]),
                [self.decode(a) for a in x["attachments"]],
            )
        if "force" in x:
            return getattr(kp, x["force"])(x["body"], x["robot"], x["link"])
        return x

    def around(self, fn: Any, world: World) -> Any:
        """``fn`` on decoded inputs (and ``fluents``, when it takes them) in ``world``'s pybullet client, its
        outputs encoded; a generator stays one. The wrapper takes exactly the keywords ``fn`` takes (the
        package passes those)."""
        import inspect

        def call(args: tuple[Any, ...], kw: dict[str, Any]) -> Any:
            utils.set_client(world.client)  # ss-pybullet talks to one global client: this world's
            with contextlib.redirect_stdout(sys.stderr):  # motion-planners prints: not our stdout
                out = fn(*(self.decode(a) for a in args), **kw)
            if inspect.isgenerator(out):
                return (None if o is None else tuple(self.encode(v) for v in o) for o in _in(world, out))
            if out is None or isinstance(out, bool):
                return out
            return tuple(self.encode(v) for v in out) if isinstance(out, tuple) else out

        if "fluents" in inspect.signature(fn).parameters:

            def with_fluents(*args: Any, fluents: Any = ()) -> Any:
                decoded = [(f[0], *(self.decode(v) for v in f[1:])) for f in fluents]
                return call(args, {"fluents": decoded})

            with_fluents.__name__ = getattr(fn, "__name__", "fn")
            return with_fluents

        def plain(*args: Any) -> Any:
            return call(args, {})

        plain.__name__ = getattr(fn, "__name__", "fn")
        return plain


def _in(world: World, gen: Any) -> Any:
    """A generator resumed in ``world``'s client (another world may have run in between)."""
    while True:
        utils.set_client(world.client)
        try:
            with contextlib.redirect_stdout(sys.stderr):
                item = next(gen)
        except StopIteration:
            return
        yield item


def _pose(pose: Any) -> list[list[float]]:
    return [[float(v) for v in pose[0]], [float(v) for v in pose[1]]]


def _tuple_pose(pose: Any) -> tuple[tuple[float, ...], tuple[float, ...]]:
    return tuple(pose[0]), tuple(pose[1])


CODEC = Codec()


class World:
    """run.py's world: pybullet DIRECT with its robot, floor, sink, stove and two blocks."""

    def __init__(self) -> None:
        self.client = utils.connect(use_gui=False)
        utils.set_client(self.client)
        self.robot, self.names, self.movable = run.load_world()
        self.fixed = run.get_fixed(self.robot, self.movable)


def make_world(values: dict[str, Any]) -> World:
    return World()


def close_world(world: World) -> None:
    utils.set_client(world.client)
    utils.disconnect()


def STREAMS(world: World) -> dict[str, Any]:  # the package interface's name
    """The stream map of run.py's ``pddlstream_from_problem(robot, movable=movable, teleport=teleport)``."""
    robot, fixed, teleport, grasp_name = world.robot, world.fixed, TELEPORT, "top"

    def c(fn: Any) -> Any:
        return CODEC.around(fn, world)

    return {
        "sample-pose": from_gen_fn(c(kp.get_stable_gen(fixed))),
        "sample-grasp": from_gen_fn(c(kp.get_grasp_gen(robot, grasp_name))),
        "inverse-kinematics": from_fn(c(kp.get_ik_fn(robot, fixed, teleport))),
        "plan-free-motion": from_fn(c(kp.get_free_motion_gen(robot, fixed, teleport))),
        "plan-holding-motion": from_fn(c(kp.get_holding_motion_gen(robot, fixed, teleport))),
        "test-cfree-pose-pose": from_test(c(tamp_streams.get_cfree_pose_pose_test())),
        "test-cfree-approach-pose": from_test(c(tamp_streams.get_cfree_obj_approach_pose_test())),
        "test-cfree-traj-pose": from_test(c(negate_test(kp.get_movable_collision_test()))),
        # 'TrajCollision': get_movable_collision_test(),  (its predicate is commented out in stream.pddl)
    }


def _kitchen() -> Problem:
    """run.py's ``main()``: ``connect``, ``load_world()``, then ``pddlstream_from_problem``'s init, goal."""
    world = World()
    try:
        with contextlib.redirect_stdout(sys.stderr):  # its prints are no output of `etamp plan --json`
            problem = run.pddlstream_from_problem(world.robot, movable=world.movable, teleport=TELEPORT)
        _, _, _, _, init, goal = problem
        memo: dict[int, Any] = {}
        init = [tuple(CODEC.encode(v, memo) for v in fact) for fact in init]
        goal = tuple(CODEC.encode(v, memo) for v in goal)
        return Problem(list(init), _goal(goal))
    finally:
        close_world(world)


def _goal(goal: Any) -> Any:
    return tuple(_goal(g) if isinstance(g, list) and g and isinstance(g[0], str) else g for g in goal)


PROBLEMS = {"kitchen": _kitchen}
