; cook (paper Fig. 4): every body is washed on the sink, then cooked on the stove, by a Panda on a
; planar base. Names and parameter orders follow domains/CONTRACT.md.
(define (domain cook)
  (:requirements :strips :typing :equality :negative-preconditions :derived-predicates :action-costs)
  (:types body region pose grasp conf traj)
  (:predicates
    (Graspable ?b - body) (Region ?r - region) (Sink ?r - region) (Stove ?r - region)
    (Pose ?b - body ?p - pose) (Supported ?b - body ?p - pose ?r - region)
    (Grasp ?b - body ?g - grasp) (Conf ?q - conf)
    (Kin ?b - body ?p - pose ?g - grasp ?q - conf ?t - traj)
    (BaseMotion ?q1 - conf ?q2 - conf ?t - traj)
    (HoldingBaseMotion ?q1 - conf ?q2 - conf ?b - body ?g - grasp ?t - traj)
    (AtPose ?b - body ?p - pose) (AtGrasp ?b - body ?g - grasp) (AtConf ?q - conf)
    (HandEmpty) (CanMove) (Visited ?b - body ?p - pose) (Cleaned ?b - body) (Cooked ?b - body)
    (On ?b - body ?r - region))
  (:functions (total-cost) - number)
  (:derived (On ?b - body ?r - region)
    (exists (?p - pose) (and (AtPose ?b ?p) (Supported ?b ?p ?r))))

  ; CanMove alternates motions with picks and places, so a plan never chains two motions; Visited keeps a
  ; body from returning to a pose it held (such a return only undoes moves). Together they make every
  ; plan loop-free and the plan space finite, so the top-k planner can exhaust it on small tasks.
  (:action move_base
    :parameters (?bq1 - conf ?bq2 - conf ?t - traj)
    :precondition (and (BaseMotion ?bq1 ?bq2 ?t) (AtConf ?bq1) (HandEmpty) (CanMove) (not (= ?bq1 ?bq2)))
    :effect (and (AtConf ?bq2) (not (AtConf ?bq1)) (not (CanMove)) (increase (total-cost) 1)))
  (:action move_base_holding
    :parameters (?bq1 - conf ?bq2 - conf ?b - body ?g - grasp ?t - traj)
    :precondition (and (HoldingBaseMotion ?bq1 ?bq2 ?b ?g ?t) (AtConf ?bq1) (AtGrasp ?b ?g) (CanMove) (not (= ?bq1 ?bq2)))
    :effect (and (AtConf ?bq2) (not (AtConf ?bq1)) (not (CanMove)) (increase (total-cost) 1)))
  (:action pick
    :parameters (?b - body ?p - pose ?g - grasp ?bq - conf ?t - traj)
    :precondition (and (Kin ?b ?p ?g ?bq ?t) (AtPose ?b ?p) (HandEmpty) (AtConf ?bq))
    :effect (and (AtGrasp ?b ?g) (CanMove) (Visited ?b ?p) (not (AtPose ?b ?p)) (not (HandEmpty)) (increase (total-cost) 1)))
  (:action place
    :parameters (?b - body ?p - pose ?g - grasp ?bq - conf ?t - traj)
    :precondition (and (Kin ?b ?p ?g ?bq ?t) (AtGrasp ?b ?g) (AtConf ?bq) (not (Visited ?b ?p)))
    :effect (and (AtPose ?b ?p) (HandEmpty) (CanMove) (Visited ?b ?p) (not (AtGrasp ?b ?g)) (increase (total-cost) 1)))
  (:action clean
    :parameters (?b - body ?r - region)
    :precondition (and (Sink ?r) (On ?b ?r) (not (Cleaned ?b)))
    :effect (and (Cleaned ?b) (increase (total-cost) 1)))
  (:action cook
    :parameters (?b - body ?r - region)
    :precondition (and (Stove ?r) (On ?b ?r) (Cleaned ?b) (not (Cooked ?b)))
    :effect (and (Cooked ?b) (not (Cleaned ?b)) (increase (total-cost) 1)))
)
