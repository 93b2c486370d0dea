"""The Lua side of rFSM statechart files: the ``rfsm`` module, its extensions and the ``ctx`` view.

It runs once in each statechart sandbox, after the sandbox removed the dangerous globals, and
receives ``host`` (a table of the Python functions of :class:`etasl.fsm.lua_loader.LuaStatechartRuntime`)
and ``load_text`` (the sandbox's loader of Lua text, kept as an upvalue that files cannot reach). It
returns the rfsm table, the ctx table, ``require`` and private helpers for the Python side.

Elements made by ``rfsm.state``, ``rfsm.trans``, ``rfsm.conn`` (and ``rfsm.ext.seqand``,
``rfsm.timeevent.e_after``) are marked by a metatable of this prelude and remember where they were
made (file:line), which errors name. Python objects reach Lua only as opaque handles in ``OWNER``
(a view of the statechart, a state or a transition -> its Python reference). An error a doo raises
reaches Python as a string (or a Python exception): Python never converts a Lua value whose
``__tostring`` could run outside the sandbox's limits.
"""

PRELUDE = r"""
local host, load_text = ...
local setmetatable, getmetatable, type, tostring, error = setmetatable, getmetatable, type, tostring, error
local pairs, ipairs, select, rawget, rawset, next = pairs, ipairs, select, rawget, rawset, next
local pcall, print, huge = pcall, print, math.huge
local pack, concat, insert, remove = table.pack, table.concat, table.insert, table.remove
local co_create, co_resume, co_status, co_yield = coroutine.create, coroutine.resume, coroutine.status, coroutine.yield
local getinfo, sub, rep, char = debug.getinfo, string.sub, string.rep, string.char
local G = _ENV

local KINDS, LINES = {}, setmetatable({}, { __mode = "k" })
local OWNER = setmetatable({}, { __mode = "k" })   -- view -> Python reference
local flags = { emem = false, checkevents = false, gettime = nil, gettime_line = nil }

-- error(message, level) at the innermost frame of a statechart file from that level on (a tail
-- call leaves none: then no position, and the loader names the file)
local function fail(message, level)
    local k = level + 1
    while true do
        local info = getinfo(k, "Sl")
        if info == nil then error(message, 0) end
        if sub(info.source, 1, 1) == "@" and info.currentline > 0 then
            error(sub(info.source, 2) .. ":" .. info.currentline .. ": " .. message, 0)
        end
        k = k + 1
    end
end

local function caller(level)
    local info = getinfo(level + 1, "Sl")
    if info and sub(info.source, 1, 1) == "@" and info.currentline > 0 then
        return sub(info.source, 2) .. ":" .. info.currentline
    end
    return nil
end

local function element(kind, methods)
    local mt = { __name = "rfsm." .. kind, __index = methods }
    KINDS[mt] = kind
    return mt
end

local function maker(kind)
    local mt = element(kind, { type = function() return kind == "seqand" and "state" or kind end, rfsm = true })
    return function(t)
        if t == nil then t = {} end
        if type(t) ~= "table" then
            fail("rfsm." .. kind .. " takes a table: rfsm." .. kind .. "{ ... }, got a " .. type(t), 2)
        end
        if getmetatable(t) ~= nil then
            fail("rfsm." .. kind .. ": this table is already an rfsm element or has a metatable", 2)
        end
        LINES[t] = caller(2)
        return setmetatable(t, mt)
    end
end

local function kind_of(v)
    local mt = getmetatable(v)
    return mt and KINDS[mt]
end

local function events_of(fsm, ...)
    local n, out = select("#", ...), {}
    for i = 1, n do
        local e = select(i, ...)
        if type(e) == "number" then e = tostring(e) end
        if type(e) ~= "string" or e == "" then
            fail("rfsm.send_events(fsm, ...): an event is a non-empty string, got a " .. type(e), 3)
        end
        out[i] = e
    end
    return out
end

local function owner(fsm, what)
    if fsm == nil then return nil end
    local ref = OWNER[fsm]
    if ref == nil then
        fail(what .. ": the first argument must be an fsm (what rfsm.init returned, or a hook's fsm argument), "
              .. "got a " .. type(fsm), 3)
    end
    return ref
end

local function refused(what, why)
    return function() fail(what .. " is not available in a statechart: " .. why, 2) end
end

-- a module table whose unknown fields are refused by name (never a nil call)
local function module(name, t, why)
    return setmetatable(t, { __index = function(_, k)
        fail(name .. "." .. tostring(k) .. " is not part of etasl's " .. name .. (why or ""), 2)
    end })
end

---------------------------------------------------------------------------------------------------
-- rfsm
---------------------------------------------------------------------------------------------------
local rfsm = {}
rfsm.state = maker("state")
rfsm.sista, rfsm.csta, rfsm.simple_state, rfsm.composite_state = rfsm.state, rfsm.state, rfsm.state, rfsm.state
rfsm.conn = maker("connector")
rfsm.connector = rfsm.conn
rfsm.trans = maker("transition")
rfsm.transition = rfsm.trans
rfsm.yield = co_yield

function rfsm.is_fsmobj(v) return kind_of(v) ~= nil end
function rfsm.is_state(v) local k = kind_of(v) return k == "state" or k == "seqand" end
function rfsm.is_trans(v) return kind_of(v) == "transition" end
function rfsm.is_conn(v) return kind_of(v) == "connector" end
function rfsm.is_node(v) return rfsm.is_state(v) or rfsm.is_conn(v) end
function rfsm.is_meta(key) return type(key) == "string" and sub(key, 1, 1) == "_" end
local function has_subnodes(s)
    for k, v in pairs(s) do
        if not rfsm.is_meta(k) and rfsm.is_node(v) then return true end
    end
    return false
end
function rfsm.is_composite(v) return rfsm.is_state(v) and has_subnodes(v) end
function rfsm.is_leaf(v) return rfsm.is_state(v) and not has_subnodes(v) end

-- operating a statechart (the engine is etasl's: etasl.fsm.engine.Statechart)
function rfsm.init(model)
    if not rfsm.is_state(model) then fail("rfsm.init: invalid fsm model passed to rfsm.init (not an rfsm.state)", 2) end
    return host.init(model, caller(2))
end
function rfsm.step(fsm, n) return host.step(owner(fsm, "rfsm.step"), n or 1) end
function rfsm.run(fsm) return host.step(owner(fsm, "rfsm.run"), huge) end
function rfsm.reset(fsm) host.reset(owner(fsm, "rfsm.reset")) end
function rfsm.send_events(fsm, ...) host.send(fsm ~= nil and OWNER[fsm] or nil, events_of(fsm, ...)) end
function rfsm.get_actleaf_fqn(fsm) return host.actleaf(fsm ~= nil and OWNER[fsm] or nil) end
function rfsm.get_active_conf(fsm) return host.active_conf(owner(fsm, "rfsm.get_active_conf")) end
function rfsm.get_sta_mode(s) return host.mode(owner(s, "rfsm.get_sta_mode")) end
function rfsm.exit_state(fsm, s)
    if s ~= fsm then fail("rfsm.exit_state: etasl exits only a whole statechart: rfsm.exit_state(fsm, fsm)", 2) end
    host.exit(owner(fsm, "rfsm.exit_state"))
end

-- step hooks: a list per fsm, run by one Python hook of its statechart
local step_hooks = setmetatable({}, { __mode = "k" })
local function hook_list(fsm, which, what)
    local ref = owner(fsm, what)
    local lists = step_hooks[fsm]
    if lists == nil then lists = {}; step_hooks[fsm] = lists end
    if lists[which] == nil then
        lists[which] = {}
        host.step_hooks(ref, which, lists[which])
    end
    return lists[which]
end
local function hook_add(which)
    return function(fsm, hook, where)
        if type(hook) ~= "function" then fail("rfsm." .. which .. "_step_hook_add: the hook must be a function", 2) end
        local list = hook_list(fsm, which, "rfsm." .. which .. "_step_hook_add")
        if where == "before" then insert(list, 1, hook) else list[#list + 1] = hook end
    end
end
local function hook_rm(which)
    return function(fsm, hook)
        local list = hook_list(fsm, which, "rfsm." .. which .. "_step_hook_rm")
        for i, h in ipairs(list) do
            if h == hook then remove(list, i) return true end
        end
        return false
    end
end
rfsm.pre_step_hook_add, rfsm.post_step_hook_add = hook_add("pre"), hook_add("post")
rfsm.pre_step_hook_rm, rfsm.post_step_hook_rm = hook_rm("pre"), hook_rm("post")

-- loading models: files beside the statechart (the Python side confines the names), or text
local loading = 0
local function run_model(text, chunkname, what)
    local f, err = load_text(text, chunkname, G)
    if not f then fail(what .. ": " .. tostring(err), 3) end
    loading = loading + 1
    if loading > 20 then loading = 0; fail(what .. ": models load each other more than 20 deep", 3) end
    local ok, model = pcall(f)
    loading = loading - 1
    if not ok then error(model, 0) end
    return model
end
function rfsm.load(file)
    if type(file) ~= "string" then fail("rfsm.load takes a file name, got a " .. type(file), 2) end
    local text, chunkname = host.read(file)
    local model = run_model(text, chunkname, "rfsm.load('" .. file .. "')")
    if not rfsm.is_state(model) then
        fail("rfsm.load: no valid rfsm in file '" .. file .. "' found (it must return rfsm.state{...})", 2)
    end
    return model
end
-- Lua's dofile, confined as rfsm.load is (a file beside the statechart, the same globals); it
-- returns what the file returns (rFSMGui's statecharts compose sub-states with dofile)
function G.dofile(file)
    if type(file) ~= "string" then fail("dofile takes a file name, got a " .. type(file), 2) end
    local text, chunkname = host.read(file, "dofile")
    return run_model(text, chunkname, "dofile('" .. file .. "')")
end
function rfsm.load_str(str, chunkname)
    if type(str) ~= "string" then fail("rfsm.load_str takes a string, got a " .. type(str), 2) end
    local name = type(chunkname) == "string" and chunkname or "load_str"
    local model = run_model(str, "=" .. name, "rfsm.load_str")
    if not rfsm.is_state(model) then fail("rfsm.load_str: chunk did not return a valid rfsm", 2) end
    return model
end

module("rfsm", rfsm, " (rFSM's internal functions work on its own tables; etasl's engine is in Python: "
       .. "rfsm.init, step, run, send_events, reset, get_actleaf_fqn, get_active_conf, get_sta_mode, "
       .. "pre/post_step_hook_add/rm, load, load_str are)")

---------------------------------------------------------------------------------------------------
-- rfsm.timeevent
---------------------------------------------------------------------------------------------------
local TIMEEVENT = element("timeevent", {})
TIMEEVENT.__tostring = function(self) return self.type .. "(" .. self.id .. ")" end
local anonymous = 0
local function time_event(kind)
    return function(x, id)
        local o = { type = "e_" .. kind, kind = kind }
        if id ~= nil then o.id = tostring(id) end
        if type(x) == "number" then
            o.id, o.seconds = o.id or tostring(x), x
        elseif type(x) == "function" then
            anonymous = anonymous + 1
            o.id, o.gettimeout = o.id or ("fn" .. anonymous), x
        else
            fail("e_" .. kind .. ": invalid arg 1: expected number or function, got " .. type(x), 2)
        end
        LINES[o] = caller(2)
        return setmetatable(o, TIMEEVENT)
    end
end
local timeevent = { DEBUG = false, e_after = time_event("after"), e_at = time_event("at") }
function timeevent.is_timeevent(x) return getmetatable(x) == TIMEEVENT end
function timeevent.set_gettime_hook(f)
    if type(f) ~= "function" then fail("set_gettime_hook: parameter not a function", 2) end
    flags.gettime, flags.gettime_line = f, caller(2)
end
module("rfsm.timeevent", timeevent)
rfsm.e_after, rfsm.e_at, rfsm.timeevent = timeevent.e_after, timeevent.e_at, timeevent

---------------------------------------------------------------------------------------------------
-- rfsm.emem: event memory (counted by the engine; a state's view has the live table emem)
---------------------------------------------------------------------------------------------------
local emem = {}
function emem.emem_reset(s) host.emem_reset(owner(s, "rfsm.emem.emem_reset")) end
module("rfsm.emem", emem)

local function emem_table(ref)
    return setmetatable({}, {
        __index = function(_, e) return host.emem_get(ref, e) end,
        __newindex = function(_, e, n) host.emem_set(ref, e, n) end,
        __pairs = function() return next, host.emem_all(ref), nil end,
    })
end

---------------------------------------------------------------------------------------------------
-- rfsm.ext: monitor states and sequential AND states
---------------------------------------------------------------------------------------------------
local ext = {}
function ext.gen_monitor_state(t)
    if type(t) ~= "table" or type(t.montab) ~= "table" then
        fail("gen_monitor_state: missing or invalid 'montab' argument", 2)
    end
    local montab, first = t.montab, t.break_first or t.breakfirst
    local s = rfsm.state{ entry = t.entry, exit = t.exit, doo = function(fsm)
        while true do
            for event, check in pairs(montab) do
                if check() then
                    rfsm.send_events(fsm, event)
                    if first then break end
                end
            end
            co_yield()
        end
    end }
    LINES[s] = caller(2)
    return s
end
local seqand_new = maker("seqand")
ext.seqand = function(t)
    if type(t) ~= "table" then fail("seqand takes a table of sub-statecharts, got a " .. type(t), 2) end
    if t.run and t.step then fail("Sequential AND: states must define step _OR_ run", 2) end
    if t.step ~= nil and (type(t.step) ~= "number" or t.step <= 0) then
        fail("Sequential AND: step must be a positive number", 2)
    end
    if t.order ~= nil and type(t.order) ~= "table" then
        fail("seqand: t.order must be a table of string substate names.", 2)
    end
    local s = seqand_new(t)
    LINES[s] = caller(2)
    return s
end
module("rfsm.ext", ext)

---------------------------------------------------------------------------------------------------
-- ansicolors and rfsm.pp (colored debug printers)
---------------------------------------------------------------------------------------------------
local colors = {}
local COLOR = {}
COLOR.__tostring = function(self) return self.value end
COLOR.__concat = function(a, b) return tostring(a) .. tostring(b) end
COLOR.__call = function(self, s) return self.value .. tostring(s) .. colors.reset.value end
for name, code in pairs({ reset = 0, clear = 0, default = 0, bright = 1, dim = 2, underscore = 4, blink = 5,
                          reverse = 7, hidden = 8, black = 30, red = 31, green = 32, yellow = 33, blue = 34,
                          magenta = 35, cyan = 36, white = 37, onblack = 40, onred = 41, ongreen = 42,
                          onyellow = 43, onblue = 44, onmagenta = 45, oncyan = 46, onwhite = 47 }) do
    colors[name] = setmetatable({ value = char(27) .. "[" .. code .. "m" }, COLOR)
end
module("ansicolors", colors)

local function text(v)
    if type(v) ~= "table" then return tostring(v) end
    local parts = {}
    for k, x in pairs(v) do
        parts[#parts + 1] = (type(k) == "number" and "" or tostring(k) .. "=") .. tostring(x)
        if #parts >= 16 then parts[#parts + 1] = "..." break end
    end
    return "{" .. concat(parts, ", ") .. "}"
end

local pp = {}
local TAG_COLORS = { STATE_ENTER = colors.green, STATE_EXIT = colors.red, EFFECT = colors.yellow, DOO = colors.blue,
                     EXEC_PATH = colors.cyan, ERROR = colors.red .. colors.bright, HIBERNATING = colors.magenta,
                     RAISED = colors.white .. colors.bright, TIMEEVENT = colors.yellow .. colors.bright }
function pp.dbgcolorize(name, ...)
    local args = pack(...)
    local parts = {}
    for i = 1, args.n do parts[i] = text(args[i]) end
    local head = ""
    if name then
        head = colors.cyan.value .. colors.bright.value .. tostring(name) .. ":" .. colors.reset.value .. "\t"
    end
    local tag = parts[1] or ""
    local padded = tag .. rep(" ", 20 - #tag)
    local color = TAG_COLORS[tag]
    if color then padded = tostring(color) .. padded .. colors.reset.value end
    return head .. padded .. concat(parts, " ", 2)
end
function pp.dbgcolor(name, ...) print(pp.dbgcolorize(name, ...)) end
function pp.gen_dbgcolor(name, ftab, defshow, print_fcn)
    name, ftab = name or "<unnamed SM>", ftab or {}
    if defshow == nil then defshow = true end
    print_fcn = print_fcn or print
    return function(tag, ...)
        local show = ftab[tag]
        if show == nil then show = defshow end
        if show then print_fcn(pp.dbgcolorize(name, tag, ...)) end
    end
end
function pp.fsm2str(fsm)
    local lines = {}
    for _, row in ipairs(host.rows(owner(fsm, "rfsm.pp.fsm2str"))) do
        local color = row.mode == "active" and colors.green or row.mode == "done" and colors.yellow or colors.red
        lines[#lines + 1] = rep("    ", row.depth) .. color(row.id) .. (row.depth > 0 and "[" .. row.kind .. "]" or "")
    end
    return concat(lines, "\n") .. "\n"
end
module("rfsm.pp", pp)

---------------------------------------------------------------------------------------------------
-- ctx, os, require
---------------------------------------------------------------------------------------------------
-- ctx:method(...) and ctx.method(...) both work
local ctx = {}
for _, name in ipairs({ "activate_cmd", "activate", "deactivate", "setFinishStatus" }) do
    ctx[name] = function(self, ...)
        if self == ctx then return host.ctx_call(name, ...) end
        return host.ctx_call(name, self, ...)
    end
end

-- the clock functions of os, nothing that reaches the machine
local os_table = { time = host.os_time, clock = host.os_clock, difftime = function(a, b) return a - (b or 0) end,
                   exit = host.os_exit }
for _, name in ipairs({ "execute", "getenv", "remove", "rename", "tmpname", "setlocale", "date" }) do
    os_table[name] = refused("os." .. name, "a statechart reaches no files, programs or environment of the machine "
                             .. "(os.time, os.clock and os.difftime are there)")
end
G.os = module("os", os_table)

local modules = { rfsm = rfsm, ["rfsm.timeevent"] = timeevent, rfsm_timeevent = timeevent,
                  ["rfsm.emem"] = emem, rfsm_emem = emem, ["rfsm.ext"] = ext, rfsm_ext = ext,
                  ["rfsm.pp"] = pp, rfsmpp = pp, rfsm_pp = pp, ansicolors = colors,
                  ["rfsm.await"] = {}, rfsm_await = {}, ["rfsm.checkevents"] = {}, rfsm_checkevents = {},
                  math = math, string = string, table = table, coroutine = coroutine, utf8 = utf8 }
local on_require = { ["rfsm.emem"] = "emem", rfsm_emem = "emem", ["rfsm.checkevents"] = "checkevents",
                     rfsm_checkevents = "checkevents" }
local NOT_HERE = {
    ["rfsm.marsh"] = "rFSM's model as tables: etasl fsm draw --json writes the model",
    ["rfsm.rfsm2json"] = "etasl fsm draw --json writes the model as JSON",
    ["rfsm.plantuml"] = "etasl fsm draw --plantuml writes the PlantUML diagram",
    ["rfsm.preview"] = "rFSM's preview coordination (likely, prepare) is not supported",
    ["rfsm.proto"] = "rFSM's network protocol needs sockets",
    ["rfsm.rtt"] = "it needs the Orocos RTT runtime", rttlib = "it needs the Orocos RTT runtime",
    utils = "uutils' utils is rFSM's own helper library, not part of its interface",
    lsdbus = "it needs D-Bus", socket = "a statechart opens no sockets", json = "no json library is there",
    ffi = "a statechart calls no C functions", posix = "a statechart reaches no system calls",
}
for _, name in ipairs({ "marsh", "rfsm2json", "rtt", "plantuml", "preview", "proto" }) do
    NOT_HERE["rfsm_" .. name] = NOT_HERE["rfsm." .. name]
end
local LEGACY_GLOBAL = { rfsm_timeevent = true, rfsm_emem = true, rfsm_ext = true, rfsmpp = true, rfsm_pp = true,
                        rfsm_await = true, rfsm_checkevents = true, ansicolors = true }
local function require(name)
    local m = modules[name]
    if m == nil then
        local why = NOT_HERE[name]
        if why then fail("require('" .. tostring(name) .. "'): not available in a statechart: " .. why, 2) end
        fail("require('" .. tostring(name) .. "'): a statechart file can require rfsm and its extensions "
              .. "(rfsm.timeevent, rfsm.emem, rfsm.ext, rfsm.pp, rfsm.await, rfsm.checkevents), ansicolors and "
              .. "Lua's libraries; other files are loaded with rfsm.load('file.lua')", 2)
    end
    if on_require[name] then flags[on_require[name]] = true end
    -- rFSM's modules of before 2024 were Lua 5.1 modules: require("rfsm_timeevent") also made the
    -- global rfsm_timeevent, which statecharts of that time use
    if LEGACY_GLOBAL[name] and rawget(G, name) == nil then rawset(G, name, m) end
    return m
end

---------------------------------------------------------------------------------------------------
-- for the Python side
---------------------------------------------------------------------------------------------------
local helpers = { kind = kind_of, flags = flags }
function helpers.where(v) return LINES[v] end
function helpers.owner(v) return OWNER[v] end
function helpers.capture(out, f, ...) out.r = pack(f(...)) end
function helpers.protected(out, f, ...)
    local ok, err = pcall(function(...) out.r = pack(f(...)) end, ...)
    out.ok, out.err = ok, err
end
-- a doo's coroutine stays in Lua: the Python side gets a function resuming it
function helpers.coroutine(f)
    local co = co_create(f)
    return function(out, ...)
        local r = pack(co_resume(co, ...))
        local kind = type(r[2])
        if not r[1] and kind ~= "string" and kind ~= "userdata" then
            r[2] = kind == "number" and tostring(r[2]) or ("an error object of type " .. kind)
        end
        out.r = r
        out.status = co_status(co)
    end
end
-- a view of a statechart's node for hooks (a root view is the fsm: fields set on it reach printers)
-- (like rFSM's elements, a view has :type(); the fsm's printers fsm.dbg(...) ... can be called)
local PRINTER = { dbg = true, info = true, warn = true, err = true }
function helpers.view(ref, t, counted, root, kind)
    OWNER[t] = ref
    if counted then t.emem = emem_table(ref) end
    local function type_of() return kind end
    local mt = { __index = function(_, k) if k == "type" then return type_of end end }
    if root then
        mt.__index = function(_, k)
            if k == "type" then return type_of end
            if PRINTER[k] then return function(...) host.log(ref, k, ...) end end
        end
        mt.__newindex = function(v, k, x)
            if PRINTER[k] then host.printer(ref, k, x) end
            rawset(v, k, x)
        end
    end
    return setmetatable(t, mt)
end
-- the events a getevents hook returned: strings (numbers as text), or nil and what is wrong
function helpers.event_list(t)
    if type(t) ~= "table" then return nil, "it returned a " .. type(t) .. ", not a table of events" end
    local out = {}
    for i = 1, #t do
        local e = t[i]
        if type(e) == "number" then e = tostring(e) end
        if type(e) ~= "string" or e == "" then return nil, "event " .. i .. " is a " .. type(e) .. ", not a name" end
        out[i] = e
    end
    return out
end
function helpers.print_parts(...)
    local args = pack(...)
    local parts = {}
    for i = 1, args.n do parts[i] = text(args[i]) end
    print(concat(parts, " "))
end
function helpers.run_hooks(list, fsm, events)
    for _, h in ipairs(list) do h(fsm, events) end
end
return rfsm, ctx, require, helpers
"""
