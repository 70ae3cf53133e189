; cook streams (domains/CONTRACT.md): placements on table, sink and stove; base configurations by IK.
(define (stream cook)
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
    :outputs (?bq ?t)
    :certified (and (Conf ?bq) (Kin ?b ?p ?g ?bq ?t)))
  (:stream plan-base-motion
    :inputs (?bq1 ?bq2)
    :domain (and (Conf ?bq1) (Conf ?bq2))
    :outputs (?t)
    :certified (BaseMotion ?bq1 ?bq2 ?t))
  (:stream plan-holding-base-motion
    :inputs (?bq1 ?bq2 ?b ?g)
    :domain (and (Conf ?bq1) (Conf ?bq2) (Grasp ?b ?g))
    :outputs (?t)
    :certified (HoldingBaseMotion ?bq1 ?bq2 ?b ?g ?t))
)
