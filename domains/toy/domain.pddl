; Toy transport on a 1-D table (paper Fig. 1): the action vocabulary of domains/CONTRACT.md's transport.
; Concrete semantics: domains/toy/model.py (actions) and domains/toy/streams.py (streams).
(define (domain toy-transport)
  (:requirements :strips :typing :equality :negative-preconditions :derived-predicates :action-costs)
  (:types body region pose grasp conf traj)
  (:predicates
    (Graspable ?b - body) (Stackable ?b - body ?r - region)
    (Pose ?b - body ?p - pose) (Supported ?b - body ?p - pose ?r - region)
    (Grasp ?b - body ?g - grasp) (Conf ?q - conf)
    (Kin ?b - body ?p - pose ?g - grasp ?q - conf ?t - traj)
    (FreeMotion ?q1 - conf ?q2 - conf ?t - traj)
    (HoldingMotion ?q1 - conf ?q2 - conf ?b - body ?g - grasp ?t - traj)
    (AtPose ?b - body ?p - pose) (AtGrasp ?b - body ?g - grasp) (AtConf ?q - conf)
    (HandEmpty) (CanMove) (Visited ?b - body ?p - pose)
    (On ?b - body ?r - region))
  (:functions (total-cost) - number)
  (:derived (On ?b - body ?r - region)
    (exists (?p - pose) (and (AtPose ?b ?p) (Supported ?b ?p ?r))))

  ; CanMove alternates motions with picks and places; Visited keeps a body from returning to a pose it held
  ; (as in domains/transport: plans are loop-free and the plan space finite).
  (:action move_free
    :parameters (?q1 - conf ?q2 - conf ?t - traj)
    :precondition (and (FreeMotion ?q1 ?q2 ?t) (AtConf ?q1) (HandEmpty) (CanMove) (not (= ?q1 ?q2)))
    :effect (and (AtConf ?q2) (not (AtConf ?q1)) (not (CanMove)) (increase (total-cost) 1)))
  (:action move_holding
    :parameters (?q1 - conf ?q2 - conf ?b - body ?g - grasp ?t - traj)
    :precondition (and (HoldingMotion ?q1 ?q2 ?b ?g ?t) (AtConf ?q1) (AtGrasp ?b ?g) (CanMove) (not (= ?q1 ?q2)))
    :effect (and (AtConf ?q2) (not (AtConf ?q1)) (not (CanMove)) (increase (total-cost) 1)))
  (:action pick
    :parameters (?b - body ?p - pose ?g - grasp ?q - conf ?t - traj)
    :precondition (and (Kin ?b ?p ?g ?q ?t) (AtPose ?b ?p) (HandEmpty) (AtConf ?q))
    :effect (and (AtGrasp ?b ?g) (CanMove) (Visited ?b ?p) (not (AtPose ?b ?p)) (not (HandEmpty))
                 (increase (total-cost) 1)))
  (:action place
    :parameters (?b - body ?p - pose ?g - grasp ?q - conf ?t - traj)
    :precondition (and (Kin ?b ?p ?g ?q ?t) (AtGrasp ?b ?g) (AtConf ?q) (not (Visited ?b ?p)))
    :effect (and (AtPose ?b ?p) (HandEmpty) (CanMove) (Visited ?b ?p) (not (AtGrasp ?b ?g))
                 (increase (total-cost) 1)))
)
