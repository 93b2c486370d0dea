-- require("geometric3"): lines and planes given by a point and a direction or normal vector
-- (etasl.geometric.geometric3), and the original's CAD-style constraint generators
-- (Coincident_*, Concentric, Perpendicular_*, Parallel_*, Tangent_*{ context = ctx, ... };
-- etasl.geometric_constraints), which check their fields and add their Constraint rows.

local B = ...
require("context")

local names = {
    "translate_x", "translate_y", "translate_z", "rotate_x", "rotate_y", "rotate_z",
    "angle_line_line", "angle_line_plane", "angle_plane_plane", "distance_point_point",
    "distance_point_line", "distance_point_plane", "distance_line_line", "distance_line_plane",
    "distance_plane_plane",
}
local generators = {
    "Coincident_point_point", "Coincident_point_line", "Coincident_line_point", "Coincident_point_plane",
    "Coincident_plane_point", "Coincident_line_line", "Coincident_line_plane", "Coincident_plane_plane",
    "Concentric", "Perpendicular_line_line", "Perpendicular_line_plane", "Perpendicular_plane_plane",
    "Parallel_line_line", "Parallel_line_plane", "Parallel_plane_plane", "Tangent_line_cylinder",
    "Tangent_plane_cylinder", "Tangent_line_sphere", "Tangent_plane_sphere",
}

local module = {}
for _, name in ipairs(names) do
    local key = "geometric3." .. name
    local f = function(...) return B.call(key, ...) end
    module[name] = f
    _G[name] = f
end
local table_call = B.table_call
for _, name in ipairs(generators) do
    local f = function(arg) table_call(name, arg) end -- returns nothing, as the original
    module[name] = f
    _G[name] = f
end
return module
