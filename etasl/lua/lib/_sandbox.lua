-- The sandbox core: runs once per Lua state, with the full standard library, before the globals
-- that give access to the machine are removed. It keeps the few dangerous functions it needs
-- (debug hooks and stack inspection, os.clock, load) as upvalues that spec code cannot reach, and
-- returns the private API that the Python side uses to load and run spec files.
--
-- Limits: a count hook raises an error after a number of VM instructions or seconds. Because a
-- spec could catch that error with pcall, xpcall or coroutine.resume, those are replaced by
-- versions that re-raise it once a limit is exhausted; new coroutines get the hook too (Lua
-- keeps one hook function per thread).

local config = ...

local sethook, getinfo, traceback = debug.sethook, debug.getinfo, debug.traceback
local clock, load = os.clock, load
local raw_pcall, raw_xpcall, raw_error = pcall, xpcall, error
local select, type, tostring, setmetatable, raw_getmetatable = select, type, tostring, setmetatable, getmetatable
local concat = table.concat
local co_create, co_resume, co_yield = coroutine.create, coroutine.resume, coroutine.yield
local co_status, co_running, co_isyieldable, co_close = coroutine.status, coroutine.running,
    coroutine.isyieldable, coroutine.close
local sink = config.print_sink

local INTERVAL = 1000 -- instructions between two hook calls
local LIMIT = setmetatable({}, { __tostring = function() return "etasl: sandbox limit exceeded" end })
local state = { count = 0, hooks = 0, deadline = nil, exhausted = nil }

local function hook()
    local n = state.count + 1
    state.count = n
    if n > state.hooks then
        state.exhausted = state.exhausted or "instructions"
        raw_error(LIMIT, 0)
    end
    if state.deadline ~= nil and n % 16 == 0 and clock() > state.deadline then
        state.exhausted = state.exhausted or "seconds"
        raw_error(LIMIT, 0)
    end
end

-- re-raises the limit error that a protected call caught
local function checked(ok, ...)
    if not ok and state.exhausted then raw_error(LIMIT, 0) end
    return ok, ...
end

local function safe_pcall(f, ...)
    return checked(raw_pcall(f, ...))
end

local function safe_xpcall(f, handler, ...)
    local function guarded(e)
        if state.exhausted then return e end
        return handler(e)
    end
    return checked(raw_xpcall(f, guarded, ...))
end

local function hooked_create(f)
    local co = co_create(f)
    sethook(co, hook, "", INTERVAL)
    return co
end

local function safe_resume(co, ...)
    return checked(co_resume(co, ...))
end

local function safe_wrap(f)
    local co = hooked_create(f)
    local function pass(ok, ...)
        if not ok then raw_error((...), 0) end
        return ...
    end
    return function(...) return pass(safe_resume(co, ...)) end
end

local function safe_print(...)
    local n = select("#", ...)
    local parts = {}
    for i = 1, n do parts[i] = tostring((select(i, ...))) end
    sink(concat(parts, "\t"))
end

-- the metatables of Python objects are not for specs
local function safe_getmetatable(o)
    if type(o) == "userdata" then return nil end
    return raw_getmetatable(o)
end

-- the innermost frame of a spec file (chunk names "@<path>"; shipped libraries use "=etasl:...")
local function spec_location(level)
    while true do
        local info = getinfo(level, "Sl")
        if info == nil then return nil, nil end
        if info.source:sub(1, 1) == "@" and info.currentline > 0 then
            return info.source:sub(2), info.currentline
        end
        level = level + 1
    end
end

local last = {}
local function handler(err)
    if state.exhausted then err = LIMIT end
    last.file, last.line = spec_location(2)
    last.traceback = traceback("", 2)
    return err
end

local api = {}

-- loads text (never bytecode) in the given environment
function api.load(source, chunkname, env)
    return load(source, chunkname, "t", env)
end

-- runs f(...) protected; returns ok, kind ("lua", "python", "limit", "memory"), error, file, line, traceback
function api.run(f, ...)
    last = {}
    local ok, err = raw_xpcall(f, handler, ...)
    if ok then return true end
    local kind = "lua"
    if err == LIMIT or state.exhausted then
        kind = "limit"
    elseif type(err) == "userdata" then
        kind = "python"
    elseif err == "not enough memory" then
        kind = "memory"
    end
    return false, kind, err, last.file, last.line, last.traceback
end

function api.start_limits(max_instructions, max_seconds)
    state.count, state.exhausted = 0, nil
    state.hooks = max_instructions // INTERVAL + 1
    state.deadline = max_seconds and (clock() + max_seconds) or nil
    sethook(hook, "", INTERVAL)
end

function api.stop_limits()
    sethook()
end

function api.exhausted()
    return state.exhausted
end

-- the location of the innermost spec frame, for errors found while Lua calls Python
function api.where()
    return spec_location(3)
end

api.replacements = {
    pcall = safe_pcall,
    xpcall = safe_xpcall,
    print = safe_print,
    getmetatable = safe_getmetatable,
    coroutine = {
        create = hooked_create,
        resume = safe_resume,
        wrap = safe_wrap,
        yield = co_yield,
        status = co_status,
        running = co_running,
        isyieldable = co_isyieldable,
        close = co_close,
    },
}

return api
