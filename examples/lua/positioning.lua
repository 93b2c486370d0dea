-- Section 3 of the seed: positioning tasks defined in groups. define_positioning_task defines, in a
-- group of its own, a motion of the left hand to a position and a monitor that fires 'e_arrived'
-- when it is reached; it is used for three positions. A state machine activates one group after
-- the other (ctx:activate_cmd); without one, this file activates the neutral position at the end.
-- As printed, the function read the global pos_neutral instead of its argument pos, the tasks
-- were given rob.leftee instead of the robot, and "..." stood for elided lines; fixed here.

require("context")
require("robot_definitions")
-- move to left and right arm to start pos, until positions are reached:
function define_positioning_task(ctx, name, robot,pos)
ctx:pushGroup(name)
local d_neutral = origin(robot.leftarm) - constant(pos)
Constraint{
context = ctx,
name = "left_to_neutral",
expr = d_neutral,
priority = 2,
K =1
}
Monitor{
context=ctx,
name='reached',
expr=norm(d_neutral) ,
lower=0.001 , upper=1E20,
actionname='event', argument='e_arrived'
}
ctx:popGroup()
end

rob = Robot_bimanual{ context =ctx, velscale=0.3 }
local pos_neutral = Vector(0.6,0.4,0.7)
local pos1 = Vector(0.4,0.4,0.7)
local pos2 = Vector(0.8,0.4,0.7)
define_positioning_task(ctx,'going_to_neutral',rob,pos_neutral);
define_positioning_task(ctx,'going_to_pos1',rob,pos1);
define_positioning_task(ctx,'going_to_pos2',rob,pos2);
Monitor{
context = ctx,
name = "absolute_time",
expr = time ,
lower = -1.0 , upper = 30.0,
actionname = 'event', argument = 'e_time_elapsed'
}

ctx:activate_cmd("+global.going_to_neutral")
