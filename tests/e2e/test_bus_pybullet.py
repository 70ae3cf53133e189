"""Real transport streams (pybullet + OMPL backend) evaluated through 2 worker processes over Zenoh.

Whichever worker serves a request, and whatever it evaluated before, the answer must equal the one the
backend gives in-process: the state and the seed travel with every request.
"""

from __future__ import annotations

import pytest

from domains.backends import get_backend
from domains.pybullet.compose import Composer
from domains.registry import make_model, make_scene
from domains.scene import scene_to_json
from services.coordinator.local_workers import embedded_pool
from services.planner.evaluation import EvalRequest, EvalResult
from tests.e2e.bus_support import spawn

pytestmark = pytest.mark.timeout(120)


def test_transport_streams_through_two_workers_match_in_process() -> None:
    scene = scene_to_json(make_scene("transport", bodies=2, seed=7))
    state = make_model(scene).initial_state()
    backend = get_backend("transport")
    local = backend.build_world(scene)
    try:
        grasp = backend.evaluate(local, EvalRequest("sample-grasp", ("body1",), state, seed=0)).outputs[0][0]
        poses = [EvalRequest("sample-pose", ("body1", "region2"), state, seed=s, samples=2) for s in range(8)]
        with embedded_pool(2, "t-pybullet", request_timeout_s=60) as (pool, workers):
            job = pool.bind_job("job-transport", scene)
            got_poses = [f.result(timeout=60) for f in [job.submit(r) for r in poses]]
            want_poses = [backend.evaluate(local, r) for r in poses]
            assert all(r.ok for r in got_poses)
            assert [r.outputs for r in got_poses] == [r.outputs for r in want_poses]

            iks = [
                EvalRequest("inverse-kinematics", ("body1", r.outputs[0][0], grasp), state, seed=i)
                for i, r in enumerate(got_poses)
            ]
            got_iks = [f.result(timeout=60) for f in [job.submit(r) for r in iks]]
            want_iks = [backend.evaluate(local, r) for r in iks]
            assert [(r.ok, r.outputs) for r in got_iks] == [(r.ok, r.outputs) for r in want_iks]
            assert sum(r.ok for r in got_iks) >= 4, [r.reason for r in got_iks]

            # a motion from the initial configuration to the first grasp configuration
            q_grasp = next(r.outputs[0][0] for r in got_iks if r.ok)
            motion = job.submit(
                EvalRequest("plan-free-motion", (state["robot"], q_grasp), state, seed=3)
            ).result(60)
            assert motion.ok, motion.reason

            stats = pool.stats()
            assert stats["completed"] == 17 and stats["redispatched"] == 0
            assert all(n > 0 for n in stats["per_worker_completed"].values())
            assert set(stats["per_worker_completed"]) == set(workers.ids)
            for wid in workers.ids:  # each worker built the job's world once and reused it
                hello = pool.probe(wid)
                assert (hello["worlds"], hello["worlds_built"]) == (1, 1)
            job.close()
    finally:
        backend.close_world(local)


class PoolComposer(Composer):
    """The worlds helper's hand-composed transfer, with every stream evaluated by the worker pool."""

    def __init__(self, scene, job, seed: int = 0) -> None:
        super().__init__(scene, seed)
        self.job = job

    def eval(self, stream: str, *inputs, samples: int = 1) -> EvalResult:
        self.seed += 1
        res = self.job.submit(EvalRequest(stream, tuple(inputs), self.state, self.seed, samples)).result(
            timeout=60
        )
        self.calls.append((stream, res))
        return res


def test_a_transfer_planned_through_two_workers_validates(tmp_path) -> None:
    scene = make_scene("transport", bodies=1, seed=3)
    with embedded_pool(2, "t-plan", request_timeout_s=60) as (pool, workers):
        job = pool.bind_job("job-plan", scene_to_json(scene))
        composer = PoolComposer(scene, job)
        try:
            composer.transfer("body1", "region2")
            plan = composer.plan_file()
        finally:
            composer.close()
        assert {res.worker for _, res in composer.calls} == set(workers.ids)
        job.close()
    path = tmp_path / "plan.json"
    plan.save(path)
    log = tmp_path / "validate.log"
    validate = spawn(["validate", str(path)], log=log)
    assert validate.wait(timeout=60) == 0, f"etamp validate rejected the plan:\n{log.read_text()}"
    assert "VALID" in log.read_text()
