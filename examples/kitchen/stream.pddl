; kitchen streams: placements on a surface and top grasps are the search's decisions; IK (with the approach
; from above) and the two motions are planned around the blocks where they stand now (:fluents AtPose).
(define (stream kitchen)
  (:stream sample-pose
    :inputs (?o ?r)
    :domain (and (Block ?o) (Region ?r))
    :outputs (?p)
    :certified (and (Pose ?o ?p) (Supported ?o ?p ?r)))
  (:stream sample-grasp
    :inputs (?o)
    :domain (Block ?o)
    :outputs (?g)
    :certified (Grasp ?o ?g))
  (:stream inverse-kinematics
    :inputs (?o ?p ?g)
    :domain (and (Pose ?o ?p) (Grasp ?o ?g))
    :fluents (AtPose)
    :outputs (?q ?t)
    :certified (and (Conf ?q) (Kin ?o ?p ?g ?q ?t)))
  (:stream plan-free-motion
    :inputs (?q1 ?q2)
    :domain (and (Conf ?q1) (Conf ?q2))
    :fluents (AtPose)
    :outputs (?t)
    :certified (FreeMotion ?q1 ?q2 ?t))
  (:stream plan-holding-motion
    :inputs (?q1 ?q2 ?o ?g)
    :domain (and (Conf ?q1) (Conf ?q2) (Grasp ?o ?g))
    :fluents (AtPose)
    :outputs (?t)
    :certified (HoldingMotion ?q1 ?q2 ?o ?g ?t))
  (:stream test-cfree
    :inputs (?o1 ?p1 ?o2 ?p2)
    :domain (and (Pose ?o1 ?p1) (Pose ?o2 ?p2))
    :certified (CFree ?o1 ?p1 ?o2 ?p2))
)
