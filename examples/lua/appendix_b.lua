-- Appendix B of the seed: the task specification of the demonstrator, as printed. Two changes were
-- needed to make the printed text run: the variable name pvL that the page lost in front of
-- "= Variable{...}" is restored, and the URDF is the PR2 of example-robot-data (robot_definitions).
-- (examples/lua/bimanual.lua is the tuned version that examples/bimanual/bimanual.py mirrors.)

-- load additional task specification libraries:
require("context")
require("robot_definitions")
require("task_library")
require("geometric")
-- get the robot and put some constraints on the desired posture :
r = Robot_bimanual{
context =ctx,
velscale= 1,
output = "matlab"
}
CollisionConstraint{
context = ctx,
name = "robot",
list = r.linklist,
K
=4
}
-- some postural constraints:
Constraint{
context = ctx,
name = "left_elbow_above_plane",
expr = coord_z( origin(r.elbow_left) ),
target_lower = 0.50,
priority = 1
}
Constraint{
context = ctx,
name = "right_elbow_above_plane",
expr = coord_z( origin(r.elbow_right) ),
target_lower = 0.50,
priority = 1
}
Constraint{
context = ctx,
name = "left_wrist_above_plane",
expr = coord_z( origin(r.wrist_left) ),
target_lower = 0.5,
priority = 1
}
Constraint{
context = ctx,
name = "right_wrist_above_plane",
expr = coord_z( origin(r.wrist_right) ),
target_lower = 0.5,
priority = 1
}
-- the real task at hand :
-- circle left :
nominal_velocity = constant(0.2)*time
pvL = Variable{ context = ctx, name="progress_left", vartype='feature', initial=0.0}

Constraint{
context = ctx,
name = "constant_vel_left",
expr = pvL - nominal_velocity,
K
= 0,
weight = 0.1,
priority = 2
}
leftplane = Frame(Rotation.Identity(),Vector(0.55,0.08,0.4))
lefttraj = trajectory_circular(pvL, leftplane, 0.15)
Constraint{
context = ctx,
name = "leftpos",
expr = origin(r.leftarm) - lefttraj,
K
= 4,
weight = 4,
priority = 2,
}
-- circle right :
pvR
= -constant(0.12)*time;
rightplane = Frame(Rotation.Identity(),Vector(0.55,-0.08,0.4))
righttraj = trajectory_circular( pvR, rightplane, 0.15)
Constraint{
context = ctx,
name = "rightpos",
expr = origin(r.rightarm) - righttraj,
K
= 4,
weight = 4,
priority = 2
}
-- looking at the right arm end effector with the head camera
point_of_interest = origin(r.rightarm)
camera = r.head
distance = Variable{ context=ctx, name="cam_distance", vartype="feature", initial=0.1 }
Constraint{
context = ctx,
name = "camera",
expr = point_of_interest - camera*vector(constant(0),constant(0), distance ),
K
= 2,
weight = 0.1,
priority = 2
}
------------------------------------------------------------------------------------------- The rest specifies input and output to Matlab and Ros.
------------------------------------------------------------------------------------------
