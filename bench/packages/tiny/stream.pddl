(define (stream tiny)
  (:stream pick-spot
    :inputs (?r)
    :domain (Room ?r)
    :outputs (?s)
    :certified (Spot ?r ?s)))
