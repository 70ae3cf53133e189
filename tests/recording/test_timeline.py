"""The recording as a timeline a user reads while the job runs: a skeletons table that grows, plans that
are animated as soon as they are found and replaced by cheaper ones, and a legend."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from domains.pybullet.sample_plan import plan_file, scene
from domains.toy.skeletons import two_body_skeletons
from services.recording import JobRecording, read_recording
from services.recording.plan import animate, step_index
from services.recording.robot import Kinematics
from services.recording.world import start_conf_of


def _table_rows(doc: str) -> list[list[str]]:
    return [
        [c.strip() for c in line.strip("|").split("|")]
        for line in doc.splitlines()
        if line.startswith("| ") and line[2].isdigit()
    ]


def test_skeletons_arriving_one_by_one_grow_the_table(tmp_path, monkeypatch):
    monkeypatch.setattr("services.recording.search_log.SKELETON_TABLE_INTERVAL_S", 0.0)
    path = tmp_path / "stream.rrd"
    skeletons = two_body_skeletons()
    rec = JobRecording(path, "job-stream")
    for i, s in enumerate(skeletons):  # a streaming skeleton stage: no skeletons(list) call at all
        rec.on_iteration(10 * i, {"iterations": 10 * i})
        rec.on_skeleton_added(i, s)
    rec.close()
    content = read_recording(path)
    docs = content.column("search/skeletons", "TextDocument:text", "iteration")
    sizes = [len(_table_rows(v[0])) for _, v in docs]
    assert sizes == list(range(1, len(skeletons) + 1))  # one more row with every skeleton
    rows = _table_rows(docs[-1][1][0])
    assert [r[0] for r in rows] == [str(s.index) for s in skeletons]
    assert all(r[3].endswith(" s") for r in rows)  # each one in the search, since some time
    assert "pick(body1" in rows[0][4]
    costs = content.latest("search/skeleton_costs", "BarChart:values")[0]["buffer"]
    assert costs == [s.cost for s in skeletons]


def test_the_stage_s_list_and_the_search_s_admissions_fill_one_table(tmp_path):
    path = tmp_path / "both.rrd"
    skeletons = two_body_skeletons()
    rec = JobRecording(path, "job-both")
    rec.skeletons(skeletons)  # the whole list first: none searched yet
    rec.on_skeleton_added(0, skeletons[0])  # then the root admits the cheapest
    rec.close()
    content = read_recording(path)
    first = _table_rows(content.column("search/skeletons", "TextDocument:text")[0][1][0])
    last = _table_rows(content.latest("search/skeletons", "TextDocument:text")[0])
    assert len(first) == len(last) == len(skeletons)
    assert all(r[3] == "–" for r in first)
    assert last[0][3].endswith(" s") and all(r[3] == "–" for r in last[1:])


def _robot_at(plan: dict, times: np.ndarray, link: str = "panda_grasptarget") -> np.ndarray:
    """Where ``link`` is at each time when ``plan`` alone is animated (the frame shown then)."""
    sc = plan["scene"]
    with Kinematics("panda") as kin:
        anim = animate(plan, kin, start_conf_of(sc))
    return anim.link_positions[step_index(anim.times, times), anim.link_names.index(link)], anim


def _short_plan() -> dict:
    """A plan that only lifts the arm and comes back: body1 never moves."""
    plan = copy.deepcopy(plan_file())
    plan["actions"] = [
        plan["actions"][0],
        {**plan["actions"][0], "trajectory": plan["actions"][0]["trajectory"][::-1]},
    ]
    plan["cost"] = 1.0
    return plan


@pytest.mark.parametrize("order", ["long-then-short", "short-then-long"])
def test_a_cheaper_plan_replaces_the_animation_of_the_previous_one(tmp_path, order):
    long_plan, short_plan = plan_file(), _short_plan()
    first, second = (long_plan, short_plan) if order == "long-then-short" else (short_plan, long_plan)
    path = tmp_path / f"{order}.rrd"
    rec = JobRecording(path, f"job-{order}")
    rec.world(scene())
    rec.plans_from(lambda concrete: concrete)  # the "concrete plans" here are plan files already
    rec.on_improved(first["cost"], first)
    rec.wait()  # the first animation is in the file before the second one arrives
    rec.on_improved(second["cost"], second)
    rec.plan(second)  # the job's final plan: the one animated last
    rec.close()
    assert rec.errors == 0
    content = read_recording(path)
    _, anim_first = _robot_at(first, np.zeros(1))
    _, anim_second = _robot_at(second, np.zeros(1))
    probe = np.union1d(anim_first.times, anim_second.times)
    probe = np.union1d(probe, probe + 1e-4)  # between frames too
    expected, _ = _robot_at(second, probe)
    shown = np.array(
        [
            content.latest_at("world/robot/panda_grasptarget", "Transform3D:translation", "plan", t)[0]
            for t in probe
        ]
    )
    assert np.allclose(shown, expected, atol=1e-5), "the older plan's frames still show somewhere"
    end = float(probe[-1])
    body_end = content.latest_at("world/bodies/body1", "Transform3D:translation", "plan", end)[0]
    if second is short_plan:  # it never moves body1: back on its start at every time
        assert body_end == pytest.approx([0.5, 0.0, 0.45], abs=1e-6)
        mid = float(anim_first.times[len(anim_first.times) * 3 // 4])
        assert content.latest_at("world/bodies/body1", "Transform3D:translation", "plan", mid)[
            0
        ] == pytest.approx([0.5, 0.0, 0.45], abs=1e-6)
    else:
        assert body_end == pytest.approx([0.5, -0.3, 0.45], abs=3e-3)
    steps = [v[0] for _, v in content.column("plan/steps", "TextDocument:text", "search_time")]
    assert len(steps) == 2 and steps[0].startswith("**Plan 1**") and steps[1].startswith("**Plan 2**")
    assert content.latest_at("plan/steps", "TextDocument:text", "plan", 0.0)[0].startswith("**Plan 2**")
    lines = [v[0] for _, v in content.column("log/plan", "TextLog:text", "plan")]
    assert len(lines) == len(second["actions"])  # only the final plan's action lines
    search_log = [v[0] for _, v in content.column("log/search", "TextLog:text")]
    assert any("replaces the animation of plan 1" in line for line in search_log)


def test_the_final_plan_is_animated_once_when_the_search_already_showed_it(tmp_path):
    path = tmp_path / "once.rrd"
    plan = plan_file()
    rec = JobRecording(path, "job-once")
    rec.world(scene())
    rec.plans_from(lambda concrete: concrete)
    rec.on_improved(plan["cost"], plan)
    rec.plan({**plan, "time_s": 3.0, "stats": {"x": 1}})  # the same motion, with the job's figures
    rec.close()
    content = read_recording(path)
    rows = content.column("world/robot/panda_grasptarget", "Transform3D:translation", "plan")
    _, anim = _robot_at(plan, np.zeros(1))
    assert len(rows) == len(anim.times) + 1  # one row per frame (and the world's pose at 0): not twice
    assert len(content.column("plan/steps", "TextDocument:text")) == 1


def test_the_recording_explains_itself(tmp_path):
    path = tmp_path / "legend.rrd"
    JobRecording(path, "job-legend").close()
    content = read_recording(path)
    legend = content.latest("search/legend", "TextDocument:text")[0]
    for words in ("decision", "transition", "pale", "dark", "search_time", "iteration", "plan"):
        assert words in legend
    layout = read_recording(path, blueprint=True)
    origins = {
        r.components["ViewBlueprint:space_origin"][0]
        for rows in layout.rows.values()
        for r in rows
        if r.components.get("ViewBlueprint:space_origin")
    }
    assert {"search/legend", "plan/steps", "search/skeletons"} <= origins
