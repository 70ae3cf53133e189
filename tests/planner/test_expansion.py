"""Optimistic expansion (Alg. 1): levels, one output per stream instance, provenance; retracing helpers."""

from __future__ import annotations

from domains.symbolic import symbolic_task
from services.planner.pddl.ground import Relaxed
from services.planner.skeleton import ActionStep, StreamStep
from services.planner.skeletons.expansion import Expansion, stem
from services.planner.skeletons.retrace import canonical, retrace
from services.planner.skeletons.topk import ActionPlan, parse_plan_text


def _expansion(family="transport", bodies=1, **kw) -> Expansion:
    task = symbolic_task(family, bodies)
    return Expansion(task.domain, task.streams, task.problem, **kw)


def test_levels_fire_streams_in_layers_and_reach_a_fixpoint():
    exp = _expansion()
    # level 1: sample-pose x 2 regions, sample-grasp, and the (useless but cheap) motion q0 -> q0
    assert exp.next_layer() == 4
    assert {i.stream for i in exp.instances} == {"sample-pose", "sample-grasp", "plan-free-motion"}
    # level 2: IK for body1's 3 poses with its grasp, holding motion q0 -> q0
    assert exp.next_layer() == 4
    assert sum(i.stream == "inverse-kinematics" for i in exp.instances) == 3
    # level 3: every other motion between the 4 configurations
    assert exp.next_layer() == (16 - 1) + (16 - 1)
    assert exp.next_layer() == 0  # nothing new: one output per stream instance
    assert exp.level == 4
    for obj, inst in exp.producer.items():
        assert obj in inst.outputs
    kin = [f for f in exp.facts.order if f[0] == "kin"]
    assert all(exp.certifier[f].stream == "inverse-kinematics" for f in kin)


def test_fresh_per_level_refires_instances_like_eq_8():
    exp = _expansion(fresh_per_level=True)
    exp.next_layer()
    exp.next_layer()
    poses = [i for i in exp.instances if i.stream == "sample-pose" and i.inputs == ("body1", "region2")]
    assert len(poses) == 2 and poses[0].outputs != poses[1].outputs  # #pose12a, #pose12b


def test_goal_is_relaxed_reachable_only_from_level_3():
    exp = _expansion()
    task = symbolic_task("transport", 1)
    reach = []
    for _ in range(4):
        reach.append(Relaxed(task.domain, exp.objects).reachable(exp.facts.order, task.problem.goal))
        exp.next_layer()
    assert reach == [False, False, False, True]


def test_retrace_schedules_each_producer_once_before_its_first_consumer():
    exp = _expansion()
    for _ in range(3):
        exp.next_layer()
    task = symbolic_task("transport", 1)
    ik0 = next(i for i in exp.instances if i.stream == "inverse-kinematics" and i.inputs[1] == "p_body1")
    q, t = ik0.outputs
    g = ik0.inputs[2]
    free = next(i for i in exp.instances if i.stream == "plan-free-motion" and i.inputs == ("q0", q))
    plan = ActionPlan(
        (("move_free", ("q0", q, free.outputs[0])), ("pick", ("body1", "p_body1", g, q, t))), 2.0
    )
    steps = retrace(plan, exp, task.domain)
    names = [s.stream if isinstance(s, StreamStep) else s.action for s in steps]
    assert names == ["sample-grasp", "inverse-kinematics", "plan-free-motion", "move_free", "pick"]
    canon = canonical(steps, exp)
    assert canon[1] == StreamStep("inverse-kinematics", ("body1", "p_body1", "#g1"), ("#q1", "#t1"))
    assert canon[-1] == ActionStep("pick", ("body1", "p_body1", "#g1", "#q1", "#t1"))


def test_canonical_names_make_renamed_plans_equal():
    exp = _expansion(fresh_per_level=True)
    for _ in range(3):
        exp.next_layer()
    task = symbolic_task("transport", 1)
    a, b = [i for i in exp.instances if i.stream == "sample-grasp"][:2]
    sk_a = canonical(retrace(ActionPlan((("noop", (a.outputs[0],)),), 1), exp, task.domain), exp)
    sk_b = canonical(retrace(ActionPlan((("noop", (b.outputs[0],)),), 1), exp, task.domain), exp)
    assert a.outputs != b.outputs and sk_a == sk_b


def test_stem_and_plan_file_parsing():
    assert stem("?q2") == "q" and stem("?traj") == "traj"
    plan = parse_plan_text(
        "(pick body1 p_body1 opt-1 opt-2 opt-3)\n(place a b c d e)\n; cost = 7 (general cost)\n"
    )
    assert plan.cost == 7 and plan.actions[0] == ("pick", ("body1", "p_body1", "opt-1", "opt-2", "opt-3"))
