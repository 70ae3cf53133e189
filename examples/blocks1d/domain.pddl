; blocks1d: blocks on a line, a gripper above it. A block is placed only where it overlaps no other block:
; the collision test stands behind the negated derived predicate UnsafePose, as in PDDLStream's domains.
; Moving the gripper costs the distance travelled (Dist), picking and placing one each.
(define (domain blocks1d)
  (:requirements :strips :equality :negative-preconditions :derived-predicates :action-costs)
  (:predicates
    (Block ?b) (Region ?r) (Pose ?b ?p) (Conf ?q) (Kin ?b ?p ?q)
    (Contained ?b ?p ?r) (CFree ?b1 ?p1 ?b2 ?p2)
    (AtPose ?b ?p) (AtConf ?q) (Holding ?b) (HandEmpty) (CanMove)
    (In ?b ?r) (UnsafePose ?b ?p))
  (:functions (Dist ?q1 ?q2) (total-cost))
  (:derived (In ?b ?r)
    (exists (?p) (and (AtPose ?b ?p) (Contained ?b ?p ?r))))
  (:derived (UnsafePose ?b ?p)
    (exists (?b2 ?p2) (and (Pose ?b2 ?p2) (AtPose ?b2 ?p2) (not (= ?b ?b2)) (not (CFree ?b ?p ?b2 ?p2)))))

  (:action move
    :parameters (?q1 ?q2)
    :precondition (and (Conf ?q1) (Conf ?q2) (AtConf ?q1) (CanMove) (not (= ?q1 ?q2)))
    :effect (and (AtConf ?q2) (not (AtConf ?q1)) (not (CanMove)) (increase (total-cost) (Dist ?q1 ?q2))))
  (:action pick
    :parameters (?b ?p ?q)
    :precondition (and (Kin ?b ?p ?q) (AtPose ?b ?p) (HandEmpty) (AtConf ?q))
    :effect (and (Holding ?b) (CanMove) (not (AtPose ?b ?p)) (not (HandEmpty)) (increase (total-cost) 1)))
  (:action place
    :parameters (?b ?p ?q)
    :precondition (and (Kin ?b ?p ?q) (Holding ?b) (AtConf ?q) (not (UnsafePose ?b ?p)))
    :effect (and (AtPose ?b ?p) (HandEmpty) (CanMove) (not (Holding ?b)) (increase (total-cost) 1)))
)
