(define (domain tiny)
  (:requirements :strips)
  (:predicates (Room ?r) (Spot ?r ?s) (Visited ?r))
  (:action visit
    :parameters (?r ?s)
    :precondition (Spot ?r ?s)
    :effect (Visited ?r)))
