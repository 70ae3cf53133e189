"""The toy task family: bodies on a 1-D table, pure Python, for testing the planner without pybullet.

- ``world.py``: the scene (bodies, regions) and its geometry; ``problem.py``: ``make_world(bodies, seed)``
  and ``pddl_texts(world)``; ``domain.pddl`` / ``stream.pddl``: the symbolic model (transport vocabulary);
- ``model.py``: ``ToyModel`` (the :class:`DomainModel`) and ``check_plan`` (an independent replay);
- ``streams.py``: ``make_evaluate(world)``, the stream implementations an evaluator runs;
- ``in_process.py``: ``toy(bodies)``, world, model and an in-process evaluator ready to search;
- ``skeletons.py``: hand-written skeletons (``two_body_skeletons()``: Table III's plans for 2 bodies).
"""
