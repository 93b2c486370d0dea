-- require("context"): the primitives of an eTaSL task specification.
-- Variable{}, Constraint{}, BoxConstraint{}, VelocityConstraint{}, Monitor{} check their fields
-- by name and call the etasl core; UrdfExpr and the trapezoidal motion profiles come from it too.
-- ctx and time are globals already.

local B = ...
local call, table_call = B.call, B.table_call

function Variable(arg) return table_call("Variable", arg) end
function Constraint(arg) return table_call("Constraint", arg) end
function BoxConstraint(arg) return table_call("BoxConstraint", arg) end
function VelocityConstraint(arg) return table_call("VelocityConstraint", arg) end
function Monitor(arg) return table_call("Monitor", arg) end

-- the partial derivative of an expression towards the variable called varname
function deriv(e, varname)
    return call("deriv", ctx, e, varname)
end

function UrdfExpr(dt, K_limits, velocity_scale) return call("UrdfExpr", dt, K_limits, velocity_scale) end

function create_motionprofile_trapezoidal()
    local mp = call("create_motionprofile_trapezoidal")
    mp:setProgress(time)
    return mp
end
function get_duration(mp) return call("get_duration", mp) end
function get_output_profile(mp, idx) return call("get_output_profile", mp, idx) end

-- a declared package (--package NAME=DIR, ETASL_PACKAGE_PATH), else a robot package of example-robot-data
function rospack_find(package) return B.callpy(B.crospi.rospack_find, package) end

-- a name usable as an identifier (letters, digits and underscores)
function make_identifier(s)
    return (tostring(s):gsub("[^%w_]", "_"))
end

function is_non_null(e) return e ~= nil end

-- union of two tables of named values (the second wins)
function union(a, b)
    local res = {}
    for k, v in pairs(a) do res[k] = v end
    for k, v in pairs(b) do res[k] = v end
    return res
end

-- every joint of a robot model as an output expression named after the joint
function addJointsToOutputExpression(u, context)
    for _, name in ipairs(u:getAllJointNames()) do
        if context:getScalarNdx(name) >= 0 then
            context:setOutputExpression(name, context:getScalarExpr(name))
        end
    end
end

pi = 3.14159265359

return {
    Variable = Variable, Constraint = Constraint, BoxConstraint = BoxConstraint,
    VelocityConstraint = VelocityConstraint, Monitor = Monitor, deriv = deriv, UrdfExpr = UrdfExpr,
    create_motionprofile_trapezoidal = create_motionprofile_trapezoidal, get_duration = get_duration,
    get_output_profile = get_output_profile, rospack_find = rospack_find,
    addJointsToOutputExpression = addJointsToOutputExpression, getRPY = getRPY, conditional = conditional,
    vector = vector,
}
