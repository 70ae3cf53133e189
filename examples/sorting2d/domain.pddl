; sorting2d: a gantry crane on a rail sorts parcels into bins along a floor line (2-D, x along the floor).
; A parcel is dropped only where it overlaps no other parcel (Clear, behind the negated derived predicate
; Blocked); travelling costs the Distance, lifting and dropping one each.
(define (domain sorting2d)
  (:requirements :strips :equality :negative-preconditions :derived-predicates :action-costs)
  (:predicates
    (Parcel ?o) (Bin ?b) (Fits ?o ?b)
    (Pose ?o ?p) (Hook ?o ?h) (Conf ?q) (Trajectory ?t)
    (Reach ?o ?p ?h ?q) (Travel ?q1 ?t ?q2) (Inside ?o ?p ?b) (Clear ?o ?p ?o2 ?p2)
    (AtPose ?o ?p) (AtConf ?q) (Holding ?o ?h) (Free) (CanTravel)
    (Sorted ?o ?b) (Blocked ?o ?p))
  (:functions (Distance ?q1 ?q2) (total-cost))
  (:derived (Sorted ?o ?b)
    (exists (?p) (and (Inside ?o ?p ?b) (AtPose ?o ?p))))
  (:derived (Blocked ?o ?p)
    (exists (?o2 ?p2) (and (Pose ?o2 ?p2) (AtPose ?o2 ?p2) (not (= ?o ?o2)) (not (Clear ?o ?p ?o2 ?p2)))))

  (:action travel
    :parameters (?q1 ?t ?q2)
    :precondition (and (Travel ?q1 ?t ?q2) (AtConf ?q1) (CanTravel))
    :effect (and (AtConf ?q2) (not (AtConf ?q1)) (not (CanTravel)) (increase (total-cost) (Distance ?q1 ?q2))))
  (:action lift
    :parameters (?o ?p ?h ?q)
    :precondition (and (Reach ?o ?p ?h ?q) (AtPose ?o ?p) (AtConf ?q) (Free))
    :effect (and (Holding ?o ?h) (CanTravel) (not (AtPose ?o ?p)) (not (Free)) (increase (total-cost) 1)))
  (:action drop
    :parameters (?o ?p ?h ?q)
    :precondition (and (Reach ?o ?p ?h ?q) (Holding ?o ?h) (AtConf ?q) (not (Blocked ?o ?p)))
    :effect (and (AtPose ?o ?p) (Free) (CanTravel) (not (Holding ?o ?h)) (increase (total-cost) 1)))
)
