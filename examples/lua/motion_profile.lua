-- A trapezoidal motion profile: two joints of a hand-made planar arm move from their start to their
-- end positions along synchronised trapezoidal velocity profiles of time (they start and stop together).

require("context")
require("geometric")

local q1 = Variable{ context = ctx, name = "q1", vartype = "robot", initial = -1.0 }
local q2 = Variable{ context = ctx, name = "q2", vartype = "robot", initial = -2.0 }

local mp = create_motionprofile_trapezoidal()
mp:setProgress(time)
local maxvel, maxacc = constant(1.5), constant(0.5)
mp:addOutput(constant(-1.0), constant(2.0), maxvel, maxacc)
mp:addOutput(constant(-2.0), constant(2.0), maxvel, maxacc)

Constraint{ context = ctx, name = "follow_q1", expr = q1 - get_output_profile(mp, 0), K = 4 }
Constraint{ context = ctx, name = "follow_q2", expr = q2 - get_output_profile(mp, 1), K = 4 }
Monitor{ context = ctx, name = "done", expr = time - get_duration(mp), upper = 0.0,
         actionname = "exit", argument = "e_done" }

local tip = rotate_z(q1) * translate_x(0.5) * rotate_z(q2) * translate_x(0.4)
ctx:setOutputExpression("tip_x", coord_x(origin(tip)))
ctx:setOutputExpression("tip_y", coord_y(origin(tip)))
