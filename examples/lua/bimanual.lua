-- The seed's demonstrator (section 2 and Appendix B) on the PR2, as one Lua task specification.
-- It builds the same context as examples/bimanual/bimanual.py: the same constraints in the same
-- order with the same names and values, so both give the same trace.
--
-- Both hands follow overlapping horizontal circles. The right hand runs at a constant speed; the
-- left hand's position on its circle is a feature variable (progress_left) that follows 0.2 m/s
-- softly (K = 0, low weight), so it slows down or backs off when the arms would collide. The head
-- camera follows the right hand through a feature variable (cam_distance). Elbows and wrists stay
-- above a plane; joint position and velocity limits hold; background constraints keep the posture.
--
-- Run:  etasl simulate examples/lua/bimanual.lua --duration 12 --out out/bimanual_lua.csv

require("context")
require("robot_definitions")
require("task_library")
require("geometric")

local CIRCLE_RADIUS = 0.15
local LEFT_CENTER = Vector(0.55, 0.08, 0.8)
local RIGHT_CENTER = Vector(0.55, -0.08, 0.8)
local PLANE_HEIGHT = 0.6
local COLLISION_MARGIN = 0.02

-- a small regularization, so joint velocity costs do not slow the path variable down
ctx:setSolverProperty("regularization", 1e-6)
local r = Robot_bimanual{ context = ctx, velscale = 1.0 }
CollisionConstraint{ context = ctx, name = "robot", list = r.linklist, K = 4, margin = COLLISION_MARGIN }

-- some postural constraints:
for _, name in ipairs({ "elbow_left", "elbow_right", "wrist_left", "wrist_right" }) do
    Constraint{
        context = ctx,
        name = name .. "_above_plane",
        expr = coord_z(origin(r[name])),
        target_lower = PLANE_HEIGHT,
        priority = 1,
    }
end
desired_joint_positions(ctx, "background", PR2_START, 1, 1e-5)

-- circle left: the path variable follows 0.2 m/s, but may slow down (K = 0: no catching up)
local nominal = constant(0.2) * time
local pvL = Variable{ context = ctx, name = "progress_left", vartype = "feature", initial = 0.0 }
Constraint{ context = ctx, name = "constant_vel_left", expr = pvL - nominal, K = 0, weight = 0.1, priority = 2 }
local lefttraj = trajectory_circular(pvL, Frame(Rotation.Identity(), LEFT_CENTER), CIRCLE_RADIUS)
Constraint{ context = ctx, name = "leftpos", expr = origin(r.leftarm) - lefttraj, K = 4, weight = 4, priority = 2 }

-- circle right, at a constant speed:
local pvR = -constant(0.12) * time
local righttraj = trajectory_circular(pvR, Frame(Rotation.Identity(), RIGHT_CENTER), CIRCLE_RADIUS)
Constraint{ context = ctx, name = "rightpos", expr = origin(r.rightarm) - righttraj, K = 4, weight = 4, priority = 2 }

-- looking at the right end effector with the head camera:
local distance = Variable{ context = ctx, name = "cam_distance", vartype = "feature", initial = 0.1 }
local camera_point = r.head * vector(constant(0), constant(0), distance)
Constraint{ context = ctx, name = "camera", expr = origin(r.rightarm) - camera_point, K = 2, weight = 0.1, priority = 2 }

-- outputs for the trace and the plots
for _, side in ipairs({ { "left", r.leftarm, lefttraj }, { "right", r.rightarm, righttraj } }) do
    local name, frame, traj = side[1], side[2], side[3]
    local position = origin(frame)
    ctx:setOutputExpression(name .. "_x", coord_x(position))
    ctx:setOutputExpression(name .. "_y", coord_y(position))
    ctx:setOutputExpression(name .. "_z", coord_z(position))
    ctx:setOutputExpression(name .. "_error", norm(position - traj))
end
local closest = nil
for _, pair in ipairs(r.linklist) do
    local d = link_distance(pair)
    closest = closest and minimum(closest, d) or d
end
ctx:setOutputExpression("min_link_distance", closest)
ctx:setOutputExpression("camera_error", norm(origin(r.rightarm) - camera_point))
