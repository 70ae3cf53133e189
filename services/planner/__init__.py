"""The eTAMP algorithm, pure: PDDL/stream model, top-k skeletons, PW-UCT search. No sockets, no pybullet."""
