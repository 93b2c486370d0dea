-- require("output_utils"): declare many expressions as outputs at once, as the original's library
-- of that name does.
--   output_all_<kind>_expressions(ctx)          every global of that kind, named "_" .. its name
--   output_table_<kind>_expressions(ctx, t [, prefix])   every entry of t of that kind, prefix .. key
--   output_all_expressions(ctx), output_table_expressions(ctx, t [, prefix])   all six kinds
--   output_recursive_expressions(ctx, t [, prefix])   t and its sub-tables, prefix .. key .. "_" deeper
-- <kind> is scalar, vector, rotation, frame, twist or wrench.

local B = ...
local type, pairs, ipairs, tostring, error, getmetatable = type, pairs, ipairs, tostring, error, getmetatable

local KINDS = { scalar = "Double", vector = "Vector", rotation = "Rotation", frame = "Frame", twist = "Twist",
                wrench = "Wrench" }
local ORDER = { "scalar", "vector", "rotation", "frame", "twist", "wrench" }

local function tag_of(v)
    if type(v) ~= "table" then return nil end
    local mt = getmetatable(v)
    return type(mt) == "string" and mt:match("^etasl (%a+)$") or nil
end

local function check(fname, c, t, prefix, needs_table)
    if tag_of(c) ~= "Context" then
        error(fname .. "(ctx" .. (needs_table and ", t [, prefix])" or ")") .. ": ctx must be the context, got "
            .. type(c), 3)
    end
    if needs_table and (type(t) ~= "table" or tag_of(t) ~= nil) then
        error(fname .. "(ctx, t [, prefix]): t must be a Lua table, got " .. (tag_of(t) or type(t)), 3)
    end
    return type(prefix) == "string" and prefix or ""
end

local function declare(c, t, prefix, tag)
    for k, v in pairs(t) do
        if tag_of(v) == tag then c:setOutputExpression(prefix .. tostring(k), v) end
    end
end

local M = {}
for _, kind in ipairs(ORDER) do
    local tag = KINDS[kind]
    local all, tab = "output_all_" .. kind .. "_expressions", "output_table_" .. kind .. "_expressions"
    M[all] = function(c)
        check(all, c)
        declare(c, _G, "_", tag)
    end
    M[tab] = function(c, t, prefix)
        declare(c, t, check(tab, c, t, prefix, true), tag)
    end
end

function M.output_all_expressions(c)
    check("output_all_expressions", c)
    for _, kind in ipairs(ORDER) do declare(c, _G, "_", KINDS[kind]) end
end

function M.output_table_expressions(c, t, prefix)
    prefix = check("output_table_expressions", c, t, prefix, true)
    for _, kind in ipairs(ORDER) do declare(c, t, prefix, KINDS[kind]) end
end

local function recursive(c, t, prefix, seen)
    seen[t] = true
    for _, kind in ipairs(ORDER) do declare(c, t, prefix, KINDS[kind]) end
    for k, v in pairs(t) do
        if type(v) == "table" and tag_of(v) == nil and not seen[v] then recursive(c, v, prefix .. tostring(k) .. "_", seen) end
    end
end

function M.output_recursive_expressions(c, t, prefix)
    recursive(c, t, check("output_recursive_expressions", c, t, prefix, true), {})
end

for name, f in pairs(M) do _G[name] = f end
return M
