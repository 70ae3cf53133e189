; fill1d streams: a placement inside a region (the search's decision), the one suction grasp of a block,
; the gripper's configuration above a pose, a motion between two configurations, and two tests.
(define (stream fill1d)
  (:stream sample-pose
    :inputs (?b ?s)
    :domain (Placeable ?b ?s)
    :outputs (?p)
    :certified (and (Contain ?b ?p ?s) (Pose ?b ?p)))
  (:stream grasp
    :inputs (?b)
    :domain (Block ?b)
    :outputs (?g)
    :certified (Grasp ?b ?g))
  (:stream ik
    :inputs (?b ?p ?g)
    :domain (and (Pose ?b ?p) (Grasp ?b ?g))
    :outputs (?q)
    :certified (and (Kin ?b ?q ?p ?g) (Conf ?q)))
  (:stream motion
    :inputs (?q1 ?q2)
    :domain (and (Conf ?q1) (Conf ?q2))
    :outputs (?t)
    :certified (and (Motion ?q1 ?t ?q2) (Traj ?t)))
  (:stream test-cfree
    :inputs (?b1 ?p1 ?b2 ?p2)
    :domain (and (Pose ?b1 ?p1) (Pose ?b2 ?p2))
    :certified (CFree ?b1 ?p1 ?b2 ?p2))
  (:stream test-region
    :inputs (?b ?p ?s)
    :domain (and (Pose ?b ?p) (Placeable ?b ?s))
    :certified (Contain ?b ?p ?s))
  (:function (Dist ?q1 ?q2)
    (and (Conf ?q1) (Conf ?q2)))
)
