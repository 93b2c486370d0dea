-- require("robot_definitions"): robots for task specifications.
-- Robot_bimanual{ context = ctx, velscale = 1, output = "..." } is the seed's demonstrator robot (the
-- PR2 of example-robot-data): a table of frames (leftarm, rightarm, head, shoulder_left/right,
-- elbow_left/right, wrist_left/right) and linklist, the link capsules for CollisionConstraint{}.
-- PR2_START is its start posture (joint name -> angle), iterated by pairs() in a fixed order.

local B = ...
require("context")

function Robot_bimanual(arg)
    local robot = B.table_call("Robot_bimanual", arg)
    return setmetatable(robot, {
        __index = function(_, key)
            error("Robot_bimanual has no frame '" .. tostring(key) .. "'; it has leftarm, rightarm, head, "
                .. "shoulder_left, shoulder_right, elbow_left, elbow_right, wrist_left, wrist_right, linklist", 2)
        end,
    })
end

PR2_START = B.call("robot_definitions.PR2_START")

return { Robot_bimanual = Robot_bimanual, PR2_START = PR2_START }
