-- The robot part of the seed's demonstrator, as a file of its own: the PR2 with its joint limits,
-- collision avoidance between the arms, elbows and wrists above a plane and a background posture.
-- Load it before task.lua, into the same context:
--     etasl simulate examples/lua/robot.lua examples/lua/task.lua --set speed=0.2
-- It leaves the global r (the robot's frames) for the task file.

require("context")
require("robot_definitions")
require("task_library")

PLANE_HEIGHT = 0.6
COLLISION_MARGIN = 0.02

-- a small regularization, so joint velocity costs do not slow the path variable down
ctx:setSolverProperty("regularization", 1e-6)

r = Robot_bimanual{ context = ctx, velscale = velscale or 1.0 }

CollisionConstraint{
    context = ctx,
    name = "robot",
    list = r.linklist,
    K = 4,
    margin = COLLISION_MARGIN,
}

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

-- background constraints: every joint softly towards its start value
desired_joint_positions(ctx, "background", PR2_START, 1, 1e-5)
