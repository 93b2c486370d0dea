-- require("geometric"): elementary joints, angles, distances, the camera model and a circular path
-- (the functions of etasl.geometric, with the original's names and argument orders).

local B = ...
require("context")

local names = {
    "translate_x", "translate_y", "translate_z", "rotate_x", "rotate_y", "rotate_z",
    "angle_between_vectors", "angle_between_vectors2", "angle_plane_vector", "angle_plane_plane",
    "distance_point_point", "distance_line_point", "distance_line_line", "camera_model",
    "distance_segment_segment", "distance_segment_point", "trajectory_circular",
}

local module = {}
for _, name in ipairs(names) do
    local key = "geometric." .. name
    local f = function(...) return B.call(key, ...) end
    module[name] = f
    _G[name] = f
end
return module
