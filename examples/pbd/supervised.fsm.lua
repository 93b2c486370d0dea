-- The statechart of supervised.lua: follow the trajectory; an inconsistent motion stops the task to
-- ask for a new demonstration (upload one with the task: it refits the model for the next run).
local state, trans = rfsm.state, rfsm.trans

return state {
   trans{ src='initial', tgt='following' },
   following = state {
      entry = function() ctx:activate_cmd('+global.follow') end,
      exit = function() ctx:activate_cmd('-global.follow') end
   },
   ask_for_demonstration = state { entry = function() ctx:setFinishStatus() end },
   done = state { entry = function() ctx:setFinishStatus() end },
   trans{ src='following', tgt='ask_for_demonstration', events={'follow.e_inconsistent'} },
   trans{ src='following', tgt='done', events={'follow.e_arrived'} },
}
