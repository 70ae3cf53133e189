; sorting2d streams: places in a bin (a free generator: a continuous decision), the crane's hooks on a parcel
; (a finite list: a discrete decision), where the crane stands to hold a parcel at a pose, the travel
; between two crane configurations, and two tests (two parcels apart; a pose inside a bin). Wear is a
; function no action uses (declared for a later cost model; left unimplemented).
(define (stream sorting2d)
  (:stream sample-place
    :inputs (?o ?b)
    :domain (Fits ?o ?b)
    :outputs (?p)
    :certified (and (Pose ?o ?p) (Inside ?o ?p ?b)))
  (:stream hooks
    :inputs (?o)
    :domain (Parcel ?o)
    :outputs (?h)
    :certified (Hook ?o ?h))
  (:stream reach
    :inputs (?o ?p ?h)
    :domain (and (Pose ?o ?p) (Hook ?o ?h))
    :outputs (?q)
    :certified (and (Conf ?q) (Reach ?o ?p ?h ?q)))
  (:stream plan-travel
    :inputs (?q1 ?q2)
    :domain (and (Conf ?q1) (Conf ?q2))
    :outputs (?t)
    :certified (and (Trajectory ?t) (Travel ?q1 ?t ?q2)))
  (:stream test-clear
    :inputs (?o ?p ?o2 ?p2)
    :domain (and (Pose ?o ?p) (Pose ?o2 ?p2))
    :certified (Clear ?o ?p ?o2 ?p2))
  (:stream test-inside
    :inputs (?o ?p ?b)
    :domain (and (Pose ?o ?p) (Fits ?o ?b))
    :certified (Inside ?o ?p ?b))
  (:function (Distance ?q1 ?q2)
    (and (Conf ?q1) (Conf ?q2)))
  (:function (Wear ?t)
    (Trajectory ?t))
)
