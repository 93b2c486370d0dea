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

-- String patterns run inside Lua's C code, where the count hook cannot stop them, and backtracking
-- is polynomial in the subject length with the number of repetitions as exponent. So the pattern
-- functions take short subjects and few repetitions: about 128^4/24 steps at the worst.
local MAX_PATTERN_SUBJECT, MAX_REPETITIONS = 128, 3
local raw_find, raw_match, raw_gmatch, raw_gsub, byte = string.find, string.match, string.gmatch,
    string.gsub, string.byte

local function repetitions(pattern)
    local n, i, len = 0, 1, #pattern
    while i <= len do
        local c = byte(pattern, i)
        if c == 37 then -- %x escape
            i = i + 2
        elseif c == 91 then -- [set]: skip to its closing bracket
            i = i + 1
            if byte(pattern, i) == 94 then i = i + 1 end
            if byte(pattern, i) == 93 then i = i + 1 end
            while i <= len and byte(pattern, i) ~= 93 do
                if byte(pattern, i) == 37 then i = i + 1 end
                i = i + 1
            end
            i = i + 1
        else
            if c == 42 or c == 43 or c == 45 then n = n + 1 end -- * + -
            i = i + 1
        end
    end
    return n
end

local function check_pattern(name, subject, pattern, plain)
    if type(subject) == "string" and #subject > MAX_PATTERN_SUBJECT then
        raw_error(("string.%s: in a spec, pattern functions take strings of at most %d characters (got %d)")
            :format(name, MAX_PATTERN_SUBJECT, #subject), 3)
    end
    if not plain and type(pattern) == "string" and repetitions(pattern) > MAX_REPETITIONS then
        raw_error(("string.%s: in a spec, a pattern may repeat (* + -) at most %d times: %q")
            :format(name, MAX_REPETITIONS, pattern), 3)
    end
end

-- replaced in place: the string metatable's __index is this same table, so s:find() is guarded too
string.find = function(s, p, init, plain) check_pattern("find", s, p, plain); return raw_find(s, p, init, plain) end
string.match = function(s, p, init) check_pattern("match", s, p); return raw_match(s, p, init) end
string.gmatch = function(s, p, init) check_pattern("gmatch", s, p); return raw_gmatch(s, p, init) end
string.gsub = function(s, p, r, n) check_pattern("gsub", s, p); return raw_gsub(s, p, r, n) end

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
