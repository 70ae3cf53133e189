"""The default layout of a job recording: 3D scene and plan left, search tree right,
metrics and logs below it.

The legend (``search/legend``) says what the colours, sizes and timelines mean."""

from __future__ import annotations

import rerun.blueprint as rrb

from services.recording import paths

# what the colours, sizes and timelines mean (logged under ``search/legend``, a tab of the layout)
LEGEND = """**Reading this recording**

- **Search tree** (graph): one node per tree node, in its kind's colour: grey the root (one child per
  skeleton), blue decisions (a sampled placement or grasp), orange transitions (inverse kinematics and
  motions between decisions), green a playout that reached the goal, red one that failed. The shade is the
  node's mean reward: pale when playouts through it failed early, full colour when they got deep (reward
  up to 0.2), dark when a plan was found below it (reward above 1). Bigger nodes had more visits; hover a
  node for its label, visits N and value V.
- **Skeletons**: the table grows as skeletons arrive and enter the search (the root widens over them).
- **Plan**: the newest plan's steps; in anytime mode each cheaper plan replaces the previous one.
- **Timelines**: `search_time` (seconds since the job started) and `iteration` (playouts done) show the
  search as it went; `plan` plays the newest plan's motion (pick it in the time panel and press play).
"""


def default_blueprint() -> rrb.Blueprint:
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(name="Scene and plan", origin=paths.WORLD),
                rrb.Tabs(
                    rrb.TextDocumentView(name="Plan", origin=paths.PLAN_STEPS),
                    rrb.TextLogView(name="Plan log", origin=paths.LOG_PLAN),
                ),
                row_shares=[4, 1],
            ),
            rrb.Vertical(
                rrb.GraphView(name="Search tree", origin=paths.TREE),
                rrb.Tabs(
                    *(
                        rrb.TimeSeriesView(name=group.capitalize(), origin=paths.metric_view(group))
                        for group in paths.METRIC_GROUPS
                    ),
                    rrb.TextDocumentView(name="Skeletons", origin=paths.SKELETONS),
                    rrb.BarChartView(name="Skeleton costs", origin=paths.SKELETON_COSTS),
                    rrb.TextDocumentView(name="Legend", origin=paths.LEGEND),
                ),
                rrb.TextLogView(name="Log", origin=paths.LOG),
                row_shares=[3, 2, 2],
            ),
            column_shares=[3, 2],
        ),
        # following: a viewer of a running job stays at the newest data (the tree as it grows); a finished
        # recording opens at its end (the final tree, the plan); scrub or press play to go back in time
        rrb.TimePanel(timeline=paths.SEARCH_TIME, play_state="following"),
        collapse_panels=False,
    )
