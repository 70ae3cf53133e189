"""The pybullet + OMPL library of the built-in families: worlds built from scenes, contact-based collision
checks, IK, RRT-Connect motions, the streams (placements, grasps, IK, motions, visibility, verification),
the backend a worker runs them with, and the pybullet replay of a plan (the validator's second opinion)."""
