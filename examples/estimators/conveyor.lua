-- The conveyor of conveyor.py in Lua, for the service (Python uploads are not run there):
-- a one-axis robot x follows an object on a belt of unknown, drifting speed. The camera on the
-- robot measures object_pos - x; the estimator "conveyor" publishes object_pos and its rate
-- belt_speed into the task. Run online in the service:
--   etasl upload belt examples/estimators/conveyor.lua --estimator conveyor
--   then put camera samples on etasl/belt/measure/camera
require("context")
require("estimcontext")
local camera_std = 1E-3   -- m
local speed_psd = 1E-4    -- (m/s)^2 / s: how fast the belt speed may drift

local x = Variable{context=ctx, name="x", vartype="robot", initial=0.0}
local object_pos = Variable{context=ctx, name="object_pos", vartype="uncertainty", initial=0.0, weight=0.1^2}
local belt_speed = Variable{context=ctx, name="belt_speed", vartype="uncertainty", initial=0.0, weight=0.2^2}
ctx:createInputChannelScalar("camera", 0.0)  -- for conveyor.py's driver; the service takes measure/camera
Constraint{context=ctx, name="track", expr=x - object_pos, K=K or 4.0}

local camera = Meas{name="camera", typeName="measurement", model=object_pos - x, cov=camera_std^2}
Estimator{
    context = ctx,
    name = "conveyor",
    uncertaintyVar = {"object_pos", "belt_speed"},
    measurements = {camera},
    processEquations = {belt_speed, constant(0.0)},
    processCov = {0.0, 0.0, 0.0, speed_psd}
}
