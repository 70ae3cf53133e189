; transport streams (paper Table I, split as in domains/CONTRACT.md).
(define (stream transport)
  (:stream sample-pose
    :inputs (?b ?r)
    :domain (and (Graspable ?b) (Region ?r))
    :outputs (?p)
    :certified (and (Pose ?b ?p) (Supported ?b ?p ?r)))
  (:stream sample-grasp
    :inputs (?b)
    :domain (Graspable ?b)
    :outputs (?g)
    :certified (Grasp ?b ?g))
  (:stream inverse-kinematics
    :inputs (?b ?p ?g)
    :domain (and (Pose ?b ?p) (Grasp ?b ?g))
    :outputs (?q ?t)
    :certified (and (Conf ?q) (Kin ?b ?p ?g ?q ?t)))
  (:stream plan-free-motion
    :inputs (?q1 ?q2)
    :domain (and (Conf ?q1) (Conf ?q2))
    :outputs (?t)
    :certified (FreeMotion ?q1 ?q2 ?t))
  (:stream plan-holding-motion
    :inputs (?q1 ?q2 ?b ?g)
    :domain (and (Conf ?q1) (Conf ?q2) (Grasp ?b ?g))
    :outputs (?t)
    :certified (HoldingMotion ?q1 ?q2 ?b ?g ?t))
)
