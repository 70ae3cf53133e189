; fill1d: blocks on a line under a suction gripper, written in the shape of PDDLStream's 2-D blocks
; example: a robot object, grasps from a stream, IK and motions as functions of their inputs, the region
; test in a derived predicate, and a block set down only where it clears every other block standing (a
; universal precondition over the current state, certified by a test stream per block).
(define (domain fill1d)
  (:requirements :strips :equality :negative-preconditions :derived-predicates
                 :universal-preconditions :disjunctive-preconditions :action-costs)
  (:predicates
    (Robot ?r) (Block ?b) (Region ?s) (Placeable ?b ?s)
    (Pose ?b ?p) (Grasp ?b ?g) (Conf ?q) (Traj ?t)
    (Contain ?b ?p ?s) (Kin ?b ?q ?p ?g) (Motion ?q1 ?t ?q2) (CFree ?b1 ?p1 ?b2 ?p2)
    (AtPose ?b ?p) (AtGrasp ?r ?b ?g) (AtConf ?r ?q) (HandEmpty ?r) (CanMove ?r)
    (In ?b ?s))
  (:functions (Dist ?q1 ?q2) (Cost) (total-cost))

  (:action move
    :parameters (?r ?q1 ?t ?q2)
    :precondition (and (Robot ?r) (Motion ?q1 ?t ?q2) (AtConf ?r ?q1) (CanMove ?r))
    :effect (and (AtConf ?r ?q2) (not (AtConf ?r ?q1)) (not (CanMove ?r))
                 (increase (total-cost) (Dist ?q1 ?q2))))
  (:action pick
    :parameters (?r ?b ?p ?g ?q)
    :precondition (and (Robot ?r) (Kin ?b ?q ?p ?g) (AtConf ?r ?q) (AtPose ?b ?p) (HandEmpty ?r))
    :effect (and (AtGrasp ?r ?b ?g) (CanMove ?r) (not (AtPose ?b ?p)) (not (HandEmpty ?r))
                 (increase (total-cost) (Cost))))
  (:action place
    :parameters (?r ?b ?p ?g ?q)
    :precondition (and (Robot ?r) (Kin ?b ?q ?p ?g) (AtConf ?r ?q) (AtGrasp ?r ?b ?g)
                       (forall (?b2 ?p2) (imply (and (Pose ?b2 ?p2) (AtPose ?b2 ?p2)) (CFree ?b ?p ?b2 ?p2))))
    :effect (and (AtPose ?b ?p) (HandEmpty ?r) (CanMove ?r) (not (AtGrasp ?r ?b ?g))
                 (increase (total-cost) (Cost))))

  (:derived (In ?b ?s)
    (exists (?p) (and (Contain ?b ?p ?s) (AtPose ?b ?p))))
)
