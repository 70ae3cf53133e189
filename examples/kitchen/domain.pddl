; kitchen: a Kuka iiwa arm washes blocks in a sink and cooks them on a stove (pybullet). A block is placed
; only where it overlaps no other block (the test behind the negated derived predicate UnsafePose); the
; motion and IK streams see where the blocks are (:fluents), as in PDDLStream's pybullet domains.
(define (domain kitchen)
  (:requirements :strips :equality :negative-preconditions :derived-predicates :action-costs)
  (:predicates
    (Block ?o) (Region ?r) (Sink ?r) (Stove ?r)
    (Pose ?o ?p) (Grasp ?o ?g) (Conf ?q) (Supported ?o ?p ?r) (CFree ?o1 ?p1 ?o2 ?p2)
    (Kin ?o ?p ?g ?q ?t) (FreeMotion ?q1 ?q2 ?t) (HoldingMotion ?q1 ?q2 ?o ?g ?t)
    (AtPose ?o ?p) (AtGrasp ?o ?g) (AtConf ?q) (HandEmpty) (CanMove) (Cleaned ?o) (Cooked ?o)
    (On ?o ?r) (UnsafePose ?o ?p))
  (:functions (total-cost))
  (:derived (On ?o ?r)
    (exists (?p) (and (Supported ?o ?p ?r) (AtPose ?o ?p))))
  (:derived (UnsafePose ?o ?p)
    (exists (?o2 ?p2) (and (Pose ?o2 ?p2) (AtPose ?o2 ?p2) (not (= ?o ?o2)) (not (CFree ?o ?p ?o2 ?p2)))))

  (:action move_free
    :parameters (?q1 ?q2 ?t)
    :precondition (and (FreeMotion ?q1 ?q2 ?t) (AtConf ?q1) (HandEmpty) (CanMove) (not (= ?q1 ?q2)))
    :effect (and (AtConf ?q2) (not (AtConf ?q1)) (not (CanMove)) (increase (total-cost) 1)))
  (:action move_holding
    :parameters (?q1 ?q2 ?o ?g ?t)
    :precondition (and (HoldingMotion ?q1 ?q2 ?o ?g ?t) (AtConf ?q1) (AtGrasp ?o ?g) (CanMove) (not (= ?q1 ?q2)))
    :effect (and (AtConf ?q2) (not (AtConf ?q1)) (not (CanMove)) (increase (total-cost) 1)))
  (:action pick
    :parameters (?o ?p ?g ?q ?t)
    :precondition (and (Kin ?o ?p ?g ?q ?t) (AtPose ?o ?p) (HandEmpty) (AtConf ?q))
    :effect (and (AtGrasp ?o ?g) (CanMove) (not (AtPose ?o ?p)) (not (HandEmpty)) (increase (total-cost) 1)))
  (:action place
    :parameters (?o ?p ?g ?q ?t)
    :precondition (and (Kin ?o ?p ?g ?q ?t) (AtGrasp ?o ?g) (AtConf ?q) (not (UnsafePose ?o ?p)))
    :effect (and (AtPose ?o ?p) (HandEmpty) (CanMove) (not (AtGrasp ?o ?g)) (increase (total-cost) 1)))
  (:action clean
    :parameters (?o ?r)
    :precondition (and (Block ?o) (Sink ?r) (On ?o ?r))
    :effect (and (Cleaned ?o) (increase (total-cost) 1)))
  (:action cook
    :parameters (?o ?r)
    :precondition (and (Block ?o) (Stove ?r) (On ?o ?r) (Cleaned ?o))
    :effect (and (Cooked ?o) (not (Cleaned ?o)) (increase (total-cost) 1)))
)
