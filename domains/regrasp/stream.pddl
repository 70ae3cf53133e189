; regrasp streams (domains/CONTRACT.md): five grasp directions per pose, upright placements, a fixed camera.
(define (stream regrasp)
  (:stream sample-grasp-direction
    :inputs (?b ?p)
    :domain (and (Graspable ?b) (Pose ?b ?p))
    :outputs (?g)
    :certified (and (Grasp ?b ?g) (GraspAt ?b ?p ?g)))
  (:stream sample-place
    :inputs (?b ?r)
    :domain (and (Graspable ?b) (Region ?r))
    :outputs (?p)
    :certified (and (Pose ?b ?p) (Supported ?b ?p ?r)))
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
  (:stream test-visible
    :inputs (?b ?p ?c)
    :domain (and (Pose ?b ?p) (Camera ?c))
    :certified (Visible ?b ?p ?c))
)
