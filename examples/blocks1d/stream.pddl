; blocks1d streams: placements in a region (a free generator: a decision of the search), the gripper's
; configuration above a pose, and two tests (no collision between two placed blocks; a pose inside a region).
(define (stream blocks1d)
  (:stream sample-pose
    :inputs (?b ?r)
    :domain (and (Block ?b) (Region ?r))
    :outputs (?p)
    :certified (and (Pose ?b ?p) (Contained ?b ?p ?r)))
  (:stream inverse-kinematics
    :inputs (?b ?p)
    :domain (Pose ?b ?p)
    :outputs (?q)
    :certified (and (Conf ?q) (Kin ?b ?p ?q)))
  (:stream test-cfree
    :inputs (?b1 ?p1 ?b2 ?p2)
    :domain (and (Pose ?b1 ?p1) (Pose ?b2 ?p2))
    :certified (CFree ?b1 ?p1 ?b2 ?p2))
  (:stream test-region
    :inputs (?b ?p ?r)
    :domain (and (Pose ?b ?p) (Region ?r))
    :certified (Contained ?b ?p ?r))
  (:function (Dist ?q1 ?q2)
    (and (Conf ?q1) (Conf ?q2)))
)
