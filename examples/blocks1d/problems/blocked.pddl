; Block a to the red region, which block b fills: b has to make room first.
(define (problem blocked)
  (:domain blocks1d)
  (:objects a b pa pb grey red q0)
  (:init
    (Block a) (Block b) (Region grey) (Region red)
    (Pose a pa) (Pose b pb) (AtPose a pa) (AtPose b pb)
    (Conf q0) (AtConf q0) (HandEmpty) (CanMove))
  (:goal (In a red))
  (:metric minimize (total-cost)))
