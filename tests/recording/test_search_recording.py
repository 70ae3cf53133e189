"""The search as recorded: the tree graph, the metrics and the logs, read back with the rerun-sdk."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap

import pytest
import rerun as rr

from domains.pybullet.sample_plan import scene
from domains.toy.in_process import toy
from domains.toy.skeletons import two_body_skeletons
from services.planner.search import Search, SearchConfig
from services.recording import JobRecording, read_recording


def _binary_tree(rec: JobRecording, n: int) -> None:
    for i in range(n):
        rec.on_node_added(
            i, None if i == 0 else (i - 1) // 2, "root" if i == 0 else "decision", f"sample-pose {i}"
        )
        rec.on_visit(i, 1, 0.1)
        rec.on_backup(0, i + 1, 0.5)
        rec.on_iteration(
            i + 1, {"iterations": i + 1, "tree_nodes": i + 1, "evaluations": 2 * i, "stopped_by": "x"}
        )


def test_tree_graph_has_every_node_the_observer_was_told(tmp_path):
    path = tmp_path / "tree.rrd"
    rec = JobRecording(path, "job-tree", tree_interval_s=0.0, snapshot_duty=0)
    _binary_tree(rec, 300)
    rec.on_visit(7, 12, 0.75)  # a late update: the final snapshot carries it
    rec.close()
    content = read_recording(path)
    snapshots = content.column("search/tree", "GraphNodes:node_ids", "iteration")
    assert len(snapshots) >= 3, "the graph must grow in steps as the search runs, not only at the end"
    sizes = [len(v) for _, v in snapshots]
    assert sizes == sorted(sizes) and sizes[-1] == 300
    assert set(snapshots[-1][1]) == {str(i) for i in range(300)}
    edges = content.latest("search/tree", "GraphEdges:edges")
    assert len(edges) == 299 and {"first": "3", "second": "7"} in edges
    assert content.latest("search/tree", "GraphEdges:graph_type") == [rr.components.GraphType.Directed.value]
    labels = dict(zip(snapshots[-1][1], content.latest("search/tree", "GraphNodes:labels"), strict=True))
    assert labels["7"] == "sample-pose 7\nN=12 V=0.75"
    assert content.latest("metrics/progress/tree_nodes", "Scalars:scalars") == [300.0]
    assert content.latest("metrics/quality/root_value", "Scalars:scalars") == [0.5]
    assert "metrics/progress/stopped_by" not in content.entities  # non-numeric stats are not scalars


def test_tree_snapshots_are_throttled(tmp_path):
    path = tmp_path / "throttled.rrd"
    rec = JobRecording(path, "job-throttle")  # default: at most one snapshot per 100 ms
    _binary_tree(rec, 2000)
    rec.close()
    content = read_recording(path)
    snapshots = content.column("search/tree", "GraphNodes:node_ids", "iteration")
    assert 1 <= len(snapshots) < 50 and len(snapshots[-1][1]) == 2000


def test_real_toy_search_tree_size_matches_the_search(tmp_path):
    path = tmp_path / "toy.rrd"
    rec = JobRecording(path, "job-toy", tree_interval_s=0.01)
    _world, model, ev = toy(2)
    with ev:
        s = Search(two_body_skeletons(), model, ev, SearchConfig(budget_s=10, seed=3), rec)
        result = s.run()
    rec.skeletons(two_body_skeletons())
    rec.close()
    assert result.status == "succeeded" and rec.errors == 0
    content = read_recording(path)
    nodes = content.latest("search/tree", "GraphNodes:node_ids")
    assert len(nodes) == result.stats["tree_nodes"] == s.nodes
    assert len(content.latest("search/tree", "GraphEdges:edges")) == s.nodes - 1
    assert content.latest("metrics/quality/best_cost", "Scalars:scalars") == [pytest.approx(result.cost)]
    admitted = [
        v[0] for _, v in content.column("log/search", "TextLog:text", "iteration") if "admitted" in v[0]
    ]
    assert len(admitted) == len(s.root.children) >= 2  # the blocked task needs more than the best skeleton
    failures = content.column("log/failures", "TextLog:text", "iteration")
    assert any("blocked by body2" in v[0] for _, v in failures)
    iters = [t for t, _ in content.column("search/tree", "GraphNodes:node_ids", "iteration")]
    assert iters == sorted(iters) and iters[-1] <= result.stats["iterations"]
    doc = content.latest("search/skeletons", "TextDocument:text")[0]
    rows = [line for line in doc.splitlines() if line.startswith("| ") and line[2].isdigit()]
    assert len(rows) == len(two_body_skeletons()) and "pick(body1" in doc
    assert content.latest("search/skeleton_costs", "BarChart:values") is not None


def test_failures_are_logged_but_rate_limited_and_all_counted(tmp_path):
    path = tmp_path / "fail.rrd"
    rec = JobRecording(path, "job-fail")
    for i in range(500):
        rec.on_failure("inverse-kinematics", f"no solution {i}")
    rec.failure("search", "budget exhausted")
    rec.close()
    content = read_recording(path)
    lines = [v[0] for _, v in content.column("log/failures", "TextLog:text")]
    shown = [x for x in lines if x.startswith("inverse-kinematics")]
    assert 1 <= len(shown) <= 40
    assert any(x.startswith(f"({500 - len(shown)} more failures") for x in lines)
    assert content.latest("log/job", "TextLog:text") == ["search: budget exhausted"]
    assert content.latest("log/job", "TextLog:level") == ["ERROR"]


def test_a_recording_closed_mid_way_is_readable(tmp_path):
    """A job cancelled during the search: no plan, but the world and the tree so far are there."""
    path = tmp_path / "cancelled.rrd"
    rec = JobRecording(path, "job-cancelled", tree_interval_s=0.0, snapshot_duty=0)
    rec.world(scene())
    _binary_tree(rec, 40)
    rec.failure("job", "cancelled by the user")
    rec.close()
    rec.on_node_added(99, 0, "decision", "after close")  # verbs after close are no-ops
    content = read_recording(path)
    assert len(content.latest("search/tree", "GraphNodes:node_ids")) == 40 and content.complete
    assert "world/robot/panda_hand/visual_0" in content.entities and "log/plan" not in content.entities


def test_a_killed_job_leaves_what_it_wrote_while_running(tmp_path):
    """The file is written as the job runs: SIGKILL after the logging leaves a readable, footer-less file."""
    path = tmp_path / "killed.rrd"
    script = textwrap.dedent(f"""
        import sys, time
        sys.path.insert(0, {os.getcwd()!r})
        from services.recording import JobRecording
        from domains.pybullet.sample_plan import scene
        rec = JobRecording({str(path)!r}, "job-killed", tree_interval_s=0.0, snapshot_duty=0)
        rec.world(scene())
        for i in range(25):
            rec.on_node_added(i, None if i == 0 else i - 1, "decision", f"n{{i}}")
            rec.on_iteration(i, {{"iterations": i}})
        time.sleep(1.0)  # the SDK's batcher flushes on its own (every 200 ms by default)
        print("ready", flush=True)
        time.sleep(60)
    """)
    proc = subprocess.Popen(
        [sys.executable, "-c", script],
        stdout=subprocess.PIPE,
        text=True,
        env={**os.environ, "RERUN_TELEMETRY": "false"},
    )
    try:
        assert proc.stdout.readline().strip() == "ready"
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    content = read_recording(path)
    assert content.recording_id == "job-killed" and not content.complete
    # the last snapshot before the kill (throttling may hold back the newest few nodes)
    nodes = content.latest("search/tree", "GraphNodes:node_ids")
    assert 20 <= len(nodes) <= 25 and nodes == [str(i) for i in range(len(nodes))]
    assert "world/bodies/body1/geometry" in content.entities


def test_a_recording_that_cannot_be_opened_does_not_stop_the_job(tmp_path, caplog):
    blocker = tmp_path / "not-a-dir"
    blocker.write_text("")
    rec = JobRecording(blocker / "job.rrd", "job-nowhere")
    _binary_tree(rec, 5)
    rec.metric("x", 1.0)
    rec.close()
    assert rec.closed and any("could not be opened" in r.getMessage() for r in caplog.records)


def test_the_default_layout_shows_scene_tree_metrics_and_log(tmp_path):
    path = tmp_path / "layout.rrd"
    JobRecording(path, "job-layout").close()
    layout = read_recording(path, blueprint=True)
    views = {
        (r.components["ViewBlueprint:class_identifier"][0], r.components["ViewBlueprint:space_origin"][0])
        for rows in layout.rows.values()
        for r in rows
        if r.components.get("ViewBlueprint:class_identifier")
    }
    assert {
        ("3D", "world"),
        ("Graph", "search/tree"),
        ("TextLog", "log"),
        ("TextLog", "log/plan"),
        ("TimeSeries", "metrics/quality"),
        ("TimeSeries", "metrics/workers"),
    } <= views


def test_metrics_land_in_their_group(tmp_path):
    path = tmp_path / "metrics.rrd"
    rec = JobRecording(path, "job-metrics")
    rec.metric("busy_workers", 3)
    rec.metric("best_reward", 1.1)
    rec.metric("workers/queue_depth", 7)
    rec.metric("elapsed_s", 1.0)  # the search_time timeline already says it
    rec.metric("tea", 2)
    _binary_tree(rec, 3)
    rec.close()
    content = read_recording(path)
    metrics = {e for e in content.entities if e.startswith("metrics/")}
    assert {
        "metrics/workers/busy_workers",
        "metrics/quality/best_reward",
        "metrics/workers/queue_depth",
        "metrics/job/tea",
        "metrics/progress/iterations",
        "metrics/progress/evaluations",
    } <= metrics
    assert not any("elapsed" in e for e in metrics)


def test_closing_from_another_thread_while_the_search_still_reports(tmp_path):
    """A cancelled job: the coordinator closes the recording while the search thread is still calling it."""
    import threading

    path = tmp_path / "race.rrd"
    rec = JobRecording(path, "job-race", tree_interval_s=0.0, snapshot_duty=0)
    _binary_tree(rec, 50)
    stop = threading.Event()

    def search_thread():
        i = 50
        while not stop.is_set():
            rec.on_node_added(i, i // 2, "transition", f"t{i}")
            for k in range(5):
                rec.on_visit(i >> k, i, 0.2)
            rec.on_iteration(i, {"iterations": i})
            i += 1

    t = threading.Thread(target=search_thread)
    t.start()
    try:
        rec.close()
    finally:
        stop.set()
        t.join(timeout=10)
    assert rec.errors == 0
    content = read_recording(path)
    nodes = content.latest("search/tree", "GraphNodes:node_ids")
    assert content.complete and len(nodes) >= 50 and nodes[:50] == [str(i) for i in range(50)]
