(define (problem visit-kitchen) (:domain tiny)
  (:objects kitchen)
  (:init (Room kitchen))
  (:goal (Visited kitchen)))
