-- A point robot follows a demonstrated trajectory while a TrajectorySupervisor judges the executed
-- part against the model (issue 14, the seed's section 5). In group `follow`:
--   follow.e_inconsistent  when the executed motion leaves the demonstrated population
--                          (traj.consistency, NIS over its 99 % bound, above 1)
--   follow.e_arrived       at the end of the motion
-- supervised.fsm.lua stops on the first and finishes on the second. The input `floor` (off at -1) is
-- a hard floor under the robot: set it to 0.55 while the robot moves and the motion is inconsistent.
-- Parameters: model_file (default obstacle.pbd.json beside this file); for a model of two groups,
-- component (the group to start on, 1 or 2) and wall_group (a wall keeps the robot on that group's
-- side of the other: the supervisor switches to it).
--   etasl simulate examples/pbd/supervised.lua --fsm examples/pbd/supervised.fsm.lua --duration 6
require("context")
require("pbd")

local traj = DemonstratedTrajectory{ context = ctx, name = "demo", model = model_file or "obstacle.pbd.json",
                                     component = component }
local start = traj:mean_at(0.0)
local robot = vector(
    Variable{ context = ctx, name = "x", vartype = "robot", initial = start[1] },
    Variable{ context = ctx, name = "y", vartype = "robot", initial = start[2] },
    Variable{ context = ctx, name = "z", vartype = "robot", initial = start[3] })
TrajectorySupervisor{ context = ctx, trajectory = traj, executed = robot, period = 0.1 }

local floor = ctx:createInputChannelScalar("floor", -1.0)
Constraint{ context = ctx, name = "floor", expr = coord_z(robot) - floor, target_lower = 0, K = 10, priority = 0 }
if wall_group then
    local side = coord_x(traj:mean(traj.progress, wall_group))
    Constraint{ context = ctx, name = "wall", expr = coord_x(robot) - side, target_upper = 0, K = 10, priority = 0 }
end

ctx:pushGroup("follow")
Constraint{ context = ctx, name = "follow", expr = robot - traj.position, K = 4 }
Monitor{ context = ctx, name = "consistent", expr = traj.consistency, upper = 1,
         actionname = "event", argument = "e_inconsistent" }
Monitor{ context = ctx, name = "arrived", expr = traj.progress, upper = 0.999, actionname = "event", argument = "e_arrived" }
ctx:popGroup()

ctx:setOutputExpression("consistency", traj.consistency)
ctx:setOutputExpression("trajectory_x", coord_x(traj.position))
ctx:setOutputExpression("mean_x_half", coord_x(traj:mean(0.5)))
