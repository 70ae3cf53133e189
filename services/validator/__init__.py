"""The independent plan validator: does a plan file describe a motion a robot can safely execute?

It shares no code with the planner it checks: it reads only the plan file (its own reader, not the
planner's models) and the robot's URDF and collision meshes (pybullet_data's files, read as files), builds
its own world (FCL boxes, cylinders and convex link hulls), its own forward kinematics (numpy, from the
URDF) and applies its own rules and tolerances (``tolerances.py``). ``etamp validate plan.json`` runs it.

    from services.validator import validate_plan
    report = validate_plan(json.loads(Path("plan.json").read_text()))
    report.ok, report.issues[0].text()
"""

from services.validator.replay import validate_plan
from services.validator.report import Issue, Report

__all__ = ["Issue", "Report", "validate_plan"]
