; Wash both blocks in the sink and cook them on the stove.
(define (problem cook2)
  (:domain kitchen)
  (:objects a b pa pb table sink stove q0)
  (:init
    (Block a) (Block b) (Region table) (Region sink) (Region stove) (Sink sink) (Stove stove)
    (Pose a pa) (Pose b pb) (AtPose a pa) (AtPose b pb) (Supported a pa table) (Supported b pb table)
    (Conf q0) (AtConf q0) (HandEmpty) (CanMove))
  (:goal (and (Cooked a) (Cooked b)))
  (:metric minimize (total-cost)))
