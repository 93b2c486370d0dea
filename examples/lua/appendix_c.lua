-- Appendix C of the seed: a serial 7-dof robot defined by hand (as printed), and a small task for it:
-- the end effector goes to a point while the elbow keeps a height.

require("context")
require("geometric")

-- manually defining the kinematic chain for a serial 7 dof robot
-- without constraints on joint velocity and position.
function define_robot_serial(ctx,base)
local L1 = constant(0.310)
local L2 = constant(0.4)
local L3 = constant(0.390)
local L4 = constant(0.078)
local q1 = Variable{context=ctx, name="q1",vartype='robot'};
local q2 = Variable{context=ctx, name="q2",vartype='robot'};
local q3 = Variable{context=ctx, name="q3",vartype='robot'};
local q4 = Variable{context=ctx, name="q4",vartype='robot'};
local q5 = Variable{context=ctx, name="q5",vartype='robot'};
local q6 = Variable{context=ctx, name="q6",vartype='robot'};
local q7 = Variable{context=ctx, name="q7",vartype='robot'};
robot = {}
robot.elbow = cached(base * rotate_z(q1) * translate_z(L1) *
rotate_x(q2) * rotate_z(q3) * translate_z(L2) * rotate_x(q4) )
robot.wrist = cached(robot.elbow * rotate_z(q5) * translate_z(L3) )
robot.ee = cached(robot.wrist * rotate_x(q6) * rotate_z(q7) * translate_z(L4))
return robot
end

-- the task: start away from the stretched (singular) posture, reach a point, keep the elbow up
local r = define_robot_serial(ctx, Frame.Identity())
ctx:setInitialScalarValues{ q2 = 0.3, q4 = 0.6, q6 = 0.3 }
Constraint{ context = ctx, name = "ee_at_goal", expr = origin(r.ee) - Vector(0.3, 0.2, 0.6), K = 2 }
Constraint{ context = ctx, name = "elbow_height", expr = coord_z(origin(r.elbow)), target_lower = 0.5, priority = 1 }
ctx:setOutputExpression("ee_error", norm(origin(r.ee) - Vector(0.3, 0.2, 0.6)))
