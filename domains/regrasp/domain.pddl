; regrasp (paper Table IV): take body1 out of a drawer and put it on a shelf; the grasp that reaches into
; the drawer may not fit the shelf, so the robot may set the body down on the table and grasp it anew.
; A body is picked only after the camera has detected it at its pose, with a grasp direction sampled at
; that pose (GraspAt); it may be carried and placed with that grasp anywhere. Names follow domains/CONTRACT.md.
(define (domain regrasp)
  (:requirements :strips :typing :equality :negative-preconditions :derived-predicates :action-costs)
  (:types body region pose grasp conf traj camera)
  (:predicates
    (Graspable ?b - body) (Region ?r - region) (Camera ?c - camera)
    (Pose ?b - body ?p - pose) (Supported ?b - body ?p - pose ?r - region)
    (Grasp ?b - body ?g - grasp) (GraspAt ?b - body ?p - pose ?g - grasp) (Conf ?q - conf)
    (Kin ?b - body ?p - pose ?g - grasp ?q - conf ?t - traj)
    (FreeMotion ?q1 - conf ?q2 - conf ?t - traj)
    (HoldingMotion ?q1 - conf ?q2 - conf ?b - body ?g - grasp ?t - traj)
    (Visible ?b - body ?p - pose ?c - camera) (Detected ?b - body ?p - pose)
    (AtPose ?b - body ?p - pose) (AtGrasp ?b - body ?g - grasp) (AtConf ?q - conf)
    (HandEmpty) (CanMove) (Visited ?b - body ?p - pose)
    (On ?b - body ?r - region))
  (:functions (total-cost) - number)
  (:derived (On ?b - body ?r - region)
    (exists (?p - pose) (and (AtPose ?b ?p) (Supported ?b ?p ?r))))

  ; CanMove alternates motions with picks and places, so a plan never chains two motions; Visited keeps a
  ; body from returning to a pose it held (such a return only undoes moves). Together they make every
  ; plan loop-free and the plan space finite, so the top-k planner can exhaust it on small tasks.
  (:action detect-body
    :parameters (?b - body ?p - pose ?c - camera)
    :precondition (and (AtPose ?b ?p) (Visible ?b ?p ?c) (not (Detected ?b ?p)))
    :effect (and (Detected ?b ?p) (increase (total-cost) 1)))
  (:action move_free
    :parameters (?q1 - conf ?q2 - conf ?t - traj)
    :precondition (and (FreeMotion ?q1 ?q2 ?t) (AtConf ?q1) (HandEmpty) (CanMove) (not (= ?q1 ?q2)))
    :effect (and (AtConf ?q2) (not (AtConf ?q1)) (not (CanMove)) (increase (total-cost) 1)))
  (:action move_holding
    :parameters (?q1 - conf ?q2 - conf ?b - body ?g - grasp ?t - traj)
    :precondition (and (HoldingMotion ?q1 ?q2 ?b ?g ?t) (AtConf ?q1) (AtGrasp ?b ?g) (CanMove) (not (= ?q1 ?q2)))
    :effect (and (AtConf ?q2) (not (AtConf ?q1)) (not (CanMove)) (increase (total-cost) 1)))
  (:action pick
    :parameters (?b - body ?p - pose ?g - grasp ?q - conf ?t - traj)
    :precondition (and (Kin ?b ?p ?g ?q ?t) (GraspAt ?b ?p ?g) (AtPose ?b ?p) (Detected ?b ?p) (HandEmpty) (AtConf ?q))
    :effect (and (AtGrasp ?b ?g) (CanMove) (Visited ?b ?p) (not (AtPose ?b ?p)) (not (HandEmpty)) (not (Detected ?b ?p))
                 (increase (total-cost) 1)))
  (:action place
    :parameters (?b - body ?p - pose ?g - grasp ?q - conf ?t - traj)
    :precondition (and (Kin ?b ?p ?g ?q ?t) (AtGrasp ?b ?g) (AtConf ?q) (not (Visited ?b ?p)))
    :effect (and (AtPose ?b ?p) (HandEmpty) (CanMove) (Visited ?b ?p) (not (AtGrasp ?b ?g)) (increase (total-cost) 1)))
)
