; Toy transport on a 1-D table (paper Fig. 1): same action vocabulary as domains/CONTRACT.md's transport.
(define (domain toy-transport)
  (:requirements :strips :typing :derived-predicates :action-costs)
  (:types body region)
  (:predicates
    (Graspable ?b - body)
    (Stackable ?b - body ?r - region)
    (Pose ?b - body ?p)
    (Supported ?b - body ?p ?r - region)
    (Grasp ?b - body ?g)
    (Conf ?q)
    (Kin ?b - body ?p ?g ?q ?t)
    (FreeMotion ?q1 ?q2 ?t)
    (HoldingMotion ?q1 ?q2 ?b - body ?g ?t)
    (AtPose ?b - body ?p)
    (AtGrasp ?b - body ?g)
    (AtConf ?q)
    (HandEmpty)
    (CanMove)
    (On ?b - body ?r - region))
  (:functions (total-cost) - number)

  (:action move_free
    :parameters (?q1 ?q2 ?t)
    :precondition (and (FreeMotion ?q1 ?q2 ?t) (AtConf ?q1) (HandEmpty) (CanMove))
    :effect (and (AtConf ?q2) (not (AtConf ?q1)) (not (CanMove)) (increase (total-cost) 1)))

  (:action move_holding
    :parameters (?q1 ?q2 ?b - body ?g ?t)
    :precondition (and (HoldingMotion ?q1 ?q2 ?b ?g ?t) (AtConf ?q1) (AtGrasp ?b ?g) (CanMove))
    :effect (and (AtConf ?q2) (not (AtConf ?q1)) (not (CanMove)) (increase (total-cost) 1)))

  (:action pick
    :parameters (?b - body ?p ?g ?q ?t)
    :precondition (and (Kin ?b ?p ?g ?q ?t) (AtPose ?b ?p) (HandEmpty) (AtConf ?q))
    :effect (and (AtGrasp ?b ?g) (CanMove) (not (AtPose ?b ?p)) (not (HandEmpty)) (increase (total-cost) 1)))

  (:action place
    :parameters (?b - body ?p ?g ?q ?t)
    :precondition (and (Kin ?b ?p ?g ?q ?t) (AtGrasp ?b ?g) (AtConf ?q))
    :effect (and (AtPose ?b ?p) (HandEmpty) (CanMove) (not (AtGrasp ?b ?g)) (increase (total-cost) 1)))

  (:derived (On ?b - body ?r - region)
    (exists (?p) (and (AtPose ?b ?p) (Supported ?b ?p ?r))))
)
