; Blocks a and b into the red region, which block c fills: c must make room, and a must stand near one
; end of red for b to fit beside it.
(define (problem fill)
  (:domain fill1d)
  (:objects r0 a b c pa pb pc q0 grey red)
  (:init
    (Robot r0) (CanMove r0) (HandEmpty r0) (Conf q0) (AtConf r0 q0)
    (Block a) (Block b) (Block c) (Region grey) (Region red)
    (Pose a pa) (Pose b pb) (Pose c pc) (AtPose a pa) (AtPose b pb) (AtPose c pc)
    (Placeable a grey) (Placeable b grey) (Placeable c grey)
    (Placeable a red) (Placeable b red) (Placeable c red)
    (= (Cost) 1) (= (total-cost) 0))
  (:goal (and (In a red) (In b red)))
  (:metric minimize (total-cost)))
