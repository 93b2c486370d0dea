-- The task part of the seed's demonstrator: both hands follow overlapping horizontal circles and
-- the head camera follows the right hand. Needs the robot r of robot.lua, loaded before it.
-- Parameter: speed, the nominal speed of the left hand along its circle (default 0.2 m/s).

require("context")
require("task_library")
require("geometric")

CIRCLE_RADIUS = 0.15
local left_center = Vector(0.55, 0.08, 0.8)
local right_center = Vector(0.55, -0.08, 0.8)

-- circle left: the path variable follows the nominal speed, but may slow down (K = 0: no catching up)
local nominal = constant(speed or 0.2) * time
local pvL = Variable{ context = ctx, name = "progress_left", vartype = "feature", initial = 0.0 }
Constraint{
    context = ctx,
    name = "constant_vel_left",
    expr = pvL - nominal,
    K = 0,
    weight = 0.1,
    priority = 2,
}
local lefttraj = trajectory_circular(pvL, Frame(Rotation.Identity(), left_center), CIRCLE_RADIUS)
Constraint{
    context = ctx,
    name = "leftpos",
    expr = origin(r.leftarm) - lefttraj,
    K = 4,
    weight = 4,
    priority = 2,
}

-- circle right, at a constant speed:
local pvR = -constant(0.12) * time
local righttraj = trajectory_circular(pvR, Frame(Rotation.Identity(), right_center), CIRCLE_RADIUS)
Constraint{
    context = ctx,
    name = "rightpos",
    expr = origin(r.rightarm) - righttraj,
    K = 4,
    weight = 4,
    priority = 2,
}

-- looking at the right end effector with the head camera:
local distance = Variable{ context = ctx, name = "cam_distance", vartype = "feature", initial = 0.1 }
local camera_point = r.head * vector(constant(0), constant(0), distance)
Constraint{
    context = ctx,
    name = "camera",
    expr = origin(r.rightarm) - camera_point,
    K = 2,
    weight = 0.1,
    priority = 2,
}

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
