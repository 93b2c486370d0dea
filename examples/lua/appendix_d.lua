-- Appendix D of the seed: the camera model (as printed), used for visual servoing: a pan-tilt camera
-- turns until a point of the scene is at the principal point of the image.

require("context")
require("geometric")

function camera_model(cu,cv,alpha,f, CF, p)
p_rel = cached( inv(CF)*p )
u = constant(cu) + constant(f*alpha)*coord_x(p_rel)/coord_z(p_rel)
v = constant(cv) + constant(f)*coord_y(p_rel)/coord_z(p_rel)
return u,v
end

-- a 36 x 24 mm camera with a 50 mm lens at 1920 x 1280 pixels:
local alpha, f, cu, cv = 1, 1920 / 0.036 * 0.050, 960, 640

local pan = Variable{ context = ctx, name = "pan", vartype = "robot" }
local tilt = Variable{ context = ctx, name = "tilt", vartype = "robot" }
-- the camera looks along the x axis of the world (its z axis), its image x axis along -y
local mount = Frame(Rotation(0, 0, 1, -1, 0, 0, 0, -1, 0))
local camera = rotate_z(pan) * rotate_y(tilt) * mount
local point = Vector(2.0, 0.3, 0.4)

local px, py = camera_model(cu, cv, alpha, f, camera, point)
Constraint{ context = ctx, name = "image_u", expr = px, target = cu, K = 2 }
Constraint{ context = ctx, name = "image_v", expr = py, target = cv, K = 2 }
ctx:setOutputExpression("u", px)
ctx:setOutputExpression("v", py)
