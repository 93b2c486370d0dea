"""The rest of rFSM's Lua interface in etasl: rfsm.load of files beside the statechart (and nothing
else), scripts that run their own statecharts, the root's getevents and printers, rfsm.pp, guarded
connector cycles, predicates, and what is refused by name with the file and line. A statechart's
hooks act on a real task through the coordinator's TaskHandle."""

from __future__ import annotations

import os

import pytest

from etasl.cli import main
from etasl.fsm import FsmActionError, FsmError, FsmModelError, RecordingContext, Statechart, build, state, trans
from etasl.fsm.coordinator import simulate
from etasl.fsm.loader import load_statechart
from etasl.fsm.lua_files import FolderFiles, UploadedFiles
from etasl.fsm.lua_loader import load_lua_file, load_lua_statechart

from test_fsm_coordinator import one_joint
from test_fsm_rfsm_core import chart, listed, lua, script, send_run

SUB = """
local rfsm = require("rfsm")
return rfsm.csta{
   busy = rfsm.sista{ doo=function() for i = 1, 3 do greet(i); rfsm.yield() end end },
   rfsm.trans{ src='initial', tgt='busy' },
}"""
ROOT = """
local rfsm = require("rfsm")
return rfsm.csta{
   off = rfsm.sista{},
   on = rfsm.load("sub/subfsm.lua"),
   rfsm.trans{ src='initial', tgt='off' },
   rfsm.trans{ src='off', tgt='on', events={'e_done'} },
}"""


@pytest.fixture
def folder(tmp_path):
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "subfsm.lua").write_text(SUB)
    (tmp_path / "root.lua").write_text(ROOT)
    return tmp_path


# --- rfsm.load ---------------------------------------------------------------------------------------
def test_rfsm_load_composes_a_file_beside_the_statechart_sharing_its_globals(folder):
    (folder / "launch.lua").write_text("""
    greeted = {}
    function greet(i) greeted[#greeted + 1] = i end   -- visible in the loaded files too
    fsm = rfsm.init(rfsm.load('root.lua'))
    rfsm.step(fsm, 10)
    leaf = rfsm.get_actleaf_fqn(fsm)""")
    result = load_lua_file((folder / "launch.lua").read_text(), str(folder / "launch.lua"), files=FolderFiles(folder))
    g = result.statecharts[0].machine.host.sandbox.globals
    assert listed(g.greeted) == [1, 2, 3] and g.leaf == "root.on.busy"


def test_a_loaded_model_can_be_extended_before_it_is_returned(folder):
    (folder / "base.lua").write_text("""
    local state, trans = rfsm.state, rfsm.trans
    return state{ on = state{}, off = state{}, trans{src='initial', tgt='off'},
                  trans{src='on', tgt='off', events={'e_on'}}, trans{src='off', tgt='on', events={'e_off'}} }""")
    (folder / "extended.lua").write_text("""
    local model = rfsm.load("base.lua")
    model.emergency = rfsm.state{ entry=function() ctx:activate_cmd('+global.shutdown') end }
    model[#model+1] = rfsm.trans{src='on', tgt='emergency', events={'e_emergency'} }
    return model""")
    sc = Statechart(build(load_statechart(folder / "extended.lua")), ctx=RecordingContext())
    sc.run()
    send_run(sc, "e_off")
    assert send_run(sc, "e_emergency").active_leaf == "root.emergency"
    assert sc.ctx.commands == ["+global.shutdown"]


def test_dofile_composes_a_sub_state_beside_the_statechart_as_rfsm_load_does(tmp_path):
    # statecharts written with rFSMGui put a state in a file of its own: name = dofile("state.lua")
    (tmp_path / "module.lua").write_text("visited = {}\nreturn rfsm.state{ entry = function() "
                                         "visited[#visited + 1] = 'module' end }")
    (tmp_path / "chart.lua").write_text("""
    return rfsm.state{
       idle = rfsm.state{},
       module = dofile("module.lua"),
       rfsm.trans{ src = 'initial', tgt = 'idle' },
       rfsm.trans{ src = 'idle', tgt = 'module', events = {'e_go'} },
    }""")
    sc = Statechart(build(load_statechart(tmp_path / "chart.lua")), ctx=RecordingContext())
    sc.run()
    assert send_run(sc, "e_go").active_leaf == "root.module"
    assert listed(sc.machine.host.sandbox.globals.visited) == ["module"]
    (tmp_path / "chart.lua").write_text("local x = 1\nreturn rfsm.state{ a = dofile('../outside.lua') }")
    with pytest.raises(FsmModelError, match=r"chart\.lua:2: dofile\('\.\./outside\.lua'\): a statechart loads only "
                                            r"files inside its folder"):
        load_statechart(tmp_path / "chart.lua")


@pytest.mark.parametrize("name, message", [
    ("/etc/passwd", r"give a file name relative to the statechart's folder"),
    ("../outside.lua", r"a statechart loads only files inside its folder"),
    ("link.lua", r"a statechart loads only files inside its folder"),
    ("missing.lua", r"no file missing\.lua beside the statechart \(in "),
])
def test_rfsm_load_reads_only_files_inside_the_statecharts_folder(tmp_path, name, message):
    inside = tmp_path / "charts"
    inside.mkdir()
    (tmp_path / "outside.lua").write_text(ROOT)
    os.symlink(tmp_path / "outside.lua", inside / "link.lua")
    (inside / "chart.lua").write_text(f"local x = 1\nreturn rfsm.state{{ a = rfsm.load('{name}'), "
                                      "rfsm.trans{ src='initial', tgt='a' } }")
    with pytest.raises(FsmModelError, match=rf"chart\.lua:2: rfsm\.load\('{name}'\): {message}"):
        load_statechart(inside / "chart.lua")


def test_rfsm_load_looks_from_the_working_folder_too_but_only_inside_the_statecharts(tmp_path, monkeypatch, capsys):
    # rFSM's runscript.lua, run from rFSM's folder, loads "examples/hello_world.lua"
    (tmp_path / "examples").mkdir()
    (tmp_path / "examples" / "hello.lua").write_text("return rfsm.state{ a = rfsm.state{}, "
                                                     "rfsm.trans{ src='initial', tgt='a' } }")
    (tmp_path / "examples" / "run.lua").write_text("fsm = rfsm.init(rfsm.load('examples/hello.lua'))\nrfsm.run(fsm)")
    (tmp_path / "other.lua").write_text("return rfsm.state{}")
    monkeypatch.chdir(tmp_path)
    assert main(["fsm", "run", "examples/run.lua"]) == 0
    (tmp_path / "examples" / "run.lua").write_text("fsm = rfsm.init(rfsm.load('other.lua'))")
    assert main(["fsm", "run", "examples/run.lua"]) != 0
    assert "run.lua:1: rfsm.load('other.lua'): no file other.lua beside the statechart" in capsys.readouterr().err


def test_rfsm_load_of_a_statechart_given_as_text_reads_nothing_or_only_the_uploaded_files():
    source = "local m = rfsm.load('sub.lua')\nreturn rfsm.state{ a = m, rfsm.trans{ src='initial', tgt='a' } }"
    with pytest.raises(FsmModelError, match=r"up\.lua:1: rfsm\.load\('sub\.lua'\): this statechart was given as "
                                            r"text, with no files beside it"):
        load_lua_statechart(source, "up.lua")
    files = UploadedFiles({"sub.lua": SUB.replace("greet(i); ", ""), "up.lua": source})
    machine = build(load_lua_statechart(source, "up.lua", files=files))
    assert "root.a.busy" in machine.nodes
    with pytest.raises(FsmModelError, match=r"no such uploaded file \(uploaded Lua files: sub\.lua, up\.lua\)"):
        load_lua_statechart(source.replace("sub.lua", "../sub.lua"), "up.lua", files=files)


def test_files_that_load_each_other_forever_are_stopped(tmp_path):
    (tmp_path / "a.lua").write_text("return rfsm.load('a.lua')")
    with pytest.raises(FsmModelError, match=r"models load each other more than 20 deep|at most 100 files"):
        load_statechart(tmp_path / "a.lua")


# --- scripts -----------------------------------------------------------------------------------------
PING_PONG = """
local cnt = 100
local function check_cnt()
   if cnt < 0 then os.exit() end
   cnt = cnt - 1
end
fsm = rfsm.init(rfsm.csta{
   ping = rfsm.sista{ entry=check_cnt }, pong = rfsm.sista{ entry=check_cnt },
   rfsm.trans{src="initial", tgt="ping" },
   rfsm.trans{src="ping", tgt="pong", events={"e_done"}},
   rfsm.trans{src="pong", tgt="ping", events={"e_done"}},
})
rfsm.run(fsm)
never = true
"""


def test_a_script_runs_its_statecharts_and_may_end_with_os_exit():
    g, result = script(PING_PONG)
    assert result.root is None and result.exit_code is True and g.never is None
    sc = result.statecharts[0]
    assert len(sc.entered()) == 103 and sc.active_leaf == "root.pong"  # its 102nd entry ended the script


def test_a_script_is_no_statechart_file(tmp_path):
    path = tmp_path / "script.lua"
    path.write_text(PING_PONG)
    with pytest.raises(FsmModelError, match=r"script\.lua: the file returned no state, it ran 1 statechart\(s\) itself "
                                            r"with rfsm.init \(a script: run it with etasl fsm run\)"):
        load_statechart(path)


def test_etasl_fsm_run_runs_scripts_and_statecharts(tmp_path, capsys):
    (tmp_path / "script.lua").write_text(PING_PONG)
    assert main(["fsm", "run", str(tmp_path / "script.lua")]) == 0
    assert "script statechart: statechart in root.pong\nthe script ended with os.exit(True)" in capsys.readouterr().out
    (tmp_path / "chart.lua").write_text("""#!/usr/bin/lua
    return rfsm.state{ hello = rfsm.state{ entry=function() ctx:activate_cmd('+global.hello') end },
       world = rfsm.state{},
       rfsm.trans{ src='initial', tgt='hello' }, rfsm.trans{ src='hello', tgt='world', events={ 'e_go' } } }""")
    assert main(["fsm", "run", str(tmp_path / "chart.lua"), "--events", "e_go"]) == 0
    out = capsys.readouterr().out
    assert "(start): entered root, root.hello; statechart in root.hello" in out
    assert "e_go: entered root.world; statechart in root.world" in out and "commands: +global.hello" in out


def test_os_exit_in_a_statechart_file_is_refused_by_name():
    with pytest.raises(FsmModelError, match=r"chart\.lua:2: os\.exit\(\): a statechart cannot end the program"):
        chart("local x = 1\nos.exit(1)\nreturn rfsm.state{}")


# --- refused by name, with the file and line -----------------------------------------------------------
@pytest.mark.parametrize("code, message", [
    ("require('rfsm.rtt')", r"require\('rfsm\.rtt'\): not available in a statechart: it needs the Orocos RTT"),
    ("require('lsdbus')", r"require\('lsdbus'\): not available in a statechart: it needs D-Bus"),
    ("require('rfsm.marsh')", r"require\('rfsm\.marsh'\): not available in a statechart: .*etasl fsm draw --json"),
    ("require('utils')", r"require\('utils'\): not available in a statechart: uutils' utils is rFSM's own helper"),
    ("require('socket.http')", r"require\('socket\.http'\): a statechart file can require rfsm and its extensions"),
    ("rfsm.mapfsm(print, {})", r"rfsm\.mapfsm is not part of etasl's rfsm"),
    ("os.execute('sleep 1')", r"os\.execute is not available in a statechart"),
    ("os.getenv('HOME')", r"os\.getenv is not available in a statechart"),
    ("require('rfsm.timeevent').set_gettime_hook(1)", r"set_gettime_hook: parameter not a function"),
    ("require('rfsm.timeevent').e_after('soon')", r"e_after: invalid arg 1: expected number or function, got string"),
    ("require('rfsm.ext').gen_monitor_state{}", r"gen_monitor_state: missing or invalid 'montab' argument"),
    ("rfsm.state(3)", r"rfsm\.state takes a table"),
])
def test_what_is_missing_is_refused_by_name_with_the_file_and_line(code, message):
    with pytest.raises(FsmModelError, match=rf"chart\.lua:3: {message}"):
        chart(f"local x = 1\nlocal y = 2\n{code}\nreturn rfsm.state{{ a = rfsm.state{{}}, "
              "rfsm.trans{ src='initial', tgt='a' } }")


def test_idle_hook_is_refused_naming_its_line():
    with pytest.raises(FsmModelError, match=r"chart\.lua:3: the root state's field idle_hook .* is not supported"):
        chart("return rfsm.state{\n   a = rfsm.state{},\n   idle_hook = function() end,\n"
              "   rfsm.trans{ src='initial', tgt='a' } }")


def test_the_clock_functions_of_os_are_there():
    sc = chart("t, c = os.time(), os.clock()\n"
               "return rfsm.state{ a = rfsm.state{}, rfsm.trans{ src='initial', tgt='a' } }")
    assert lua(sc).t > 1_600_000_000 and lua(sc).c >= 0


# --- the root's getevents and printers; rfsm.pp --------------------------------------------------------
def test_getevents_brings_the_outside_events_at_each_step():
    sc = chart("""
    incoming = {}
    return rfsm.csta{
       getevents = function() local e = incoming; incoming = {}; return e end,
       a = rfsm.sista{}, b = rfsm.sista{},
       rfsm.trans{ src='initial', tgt='a' },
       rfsm.trans{ src='a', tgt='b', events={ 'e_go' } },
    }""")
    sc.run()
    assert sc.active_leaf == "root.a"
    sc.machine.host.sandbox.runtime.execute("incoming = { 'e_go' }")
    sc.run()
    assert sc.active_leaf == "root.b"


def test_getevents_that_returns_no_events_stops_the_statechart_naming_it():
    sc = chart("return rfsm.csta{ getevents = function() return { {} } end, a = rfsm.sista{}, "
               "rfsm.trans{ src='initial', tgt='a' } }")
    with pytest.raises(FsmActionError, match=r"getevents of the root state: event 1 is a table, not a name"):
        sc.run()


def test_the_printers_receive_rfsms_debug_tags():
    sc = chart("""
    seen, warned = {}, {}
    return rfsm.csta{
       dbg = function(tag, what) seen[#seen+1] = tag .. ' ' .. tostring(what) end,
       a = rfsm.sista{}, b = rfsm.sista{},
       rfsm.trans{ src='initial', tgt='a' },
       rfsm.trans{ src='a', tgt='b', events={ 'e_go' }, effect=function() end },
    }""")
    sc.run()
    send_run(sc, "e_go")
    seen = listed(lua(sc).seen)
    assert seen[:2] == ["STATE_ENTER root", "EXEC_PATH root.initial->root.a"]
    assert ["STATE_EXIT root.a", "EFFECT transition root.a -> root.b (e_go)", "STATE_ENTER root.b"] == [
        s for s in seen if s.startswith(("STATE_EXIT", "EFFECT", "STATE_ENTER root.b"))]
    assert "RAISED e_go" in seen and any(s.startswith("HIBERNATING") for s in seen)


def test_hooks_may_call_the_fsms_printers_and_ask_an_elements_type():
    sc = chart("""
    warned = {}
    return rfsm.csta{
       warn = function(...) warned[#warned+1] = table.concat({...}, " ") end,
       a = rfsm.sista{ entry=function(fsm, s) fsm.warn("entered a", s:type(), fsm:type()); fsm.dbg("no dbg") end },
       c = rfsm.conn{},
       rfsm.trans{ src='initial', tgt='c' }, rfsm.trans{ src='c', tgt='a' },
    }""")
    sc.run()
    assert listed(lua(sc).warned)[-1] == "entered a state state"


def test_rfsm_pp_colors_the_chosen_tags_and_a_script_sets_fsm_dbg_after_init():
    g, result = script("""
    local pp = require("rfsm.pp")
    lines = {}
    fsm = rfsm.init(rfsm.csta{ a = rfsm.sista{}, rfsm.trans{ src='initial', tgt='a' } })
    fsm.dbg = pp.gen_dbgcolor("demo", { STATE_ENTER = true }, false, function(s) lines[#lines+1] = s end)
    rfsm.run(fsm)
    tree = pp.fsm2str(fsm)""")
    lines = listed(g.lines)
    assert len(lines) == 2 and "demo:" in lines[0] and "\x1b[32mSTATE_ENTER" in lines[0] and lines[1].endswith(
        "root.a")
    assert "root" in g.tree and "\x1b[33ma\x1b[0m[LS]" in g.tree  # a is done: yellow


# --- connector cycles ------------------------------------------------------------------------------------
def test_a_cycle_of_connectors_without_guards_is_refused_when_built():
    with pytest.raises(FsmModelError, match=r"the connectors root\.conn1 -> root\.conn2 -> root\.conn1 form a cycle "
                                            r"without a guard"):
        chart("""return rfsm.csta {
           rfsm.trans{ src='initial', tgt='conn1' }, rfsm.trans{ src='conn1', tgt='conn2' },
           rfsm.trans{ src='conn2', tgt='conn1' }, conn1 = rfsm.conn{}, conn2 = rfsm.conn{} }""")


CYCLES = """
max = 50
cnt = 0
function guardA() cnt = cnt + 1; return cnt < max end
function inv_guardA() return cnt >= max end
return rfsm.csta {
   rfsm.trans{ src='initial', tgt='conn1' },
   rfsm.trans{ src='conn1', tgt='conn2', guard=guardA },
   rfsm.trans{ src='conn2', tgt='conn1', guard=guardA },
   rfsm.trans{ src='conn2', tgt='foo', guard=inv_guardA },
   rfsm.trans{ src='foo', tgt='conn1', guard=guardA, events={"e_restart"} },
   conn1 = rfsm.conn{}, conn2 = rfsm.conn{},
   foo = rfsm.state{ entry=function() cnt = 0 end },
}"""


def test_a_guarded_cycle_of_connectors_runs_until_its_guards_end_it():
    sc = chart(CYCLES)
    sc.run()
    # 49 passes went round the cycle; foo's entry reset the count, and its e_done called foo's guard once
    assert sc.active_leaf == "root.foo" and lua(sc).cnt == 1
    assert send_run(sc, "e_restart").entered() == ["root", "foo", "foo"]  # and round again


def test_a_cycle_whose_guards_do_not_end_it_stops_the_step_naming_the_cycle():
    sc = chart(CYCLES.replace("max = 50", "max = 1e9"))
    with pytest.raises(FsmActionError, match=r"a compound transition from root\.initial grew longer than 100 segments: "
                                             r"the guards of the cycle of connectors through root\.conn1, root\.conn2 "
                                             r"did not end it"):
        sc.run()


# --- predicates ----------------------------------------------------------------------------------------
def test_a_predicate_that_raises_stops_the_statechart_naming_its_transition():
    sc = chart("""return rfsm.csta{ a = rfsm.sista{}, b = rfsm.sista{}, rfsm.trans{ src='initial', tgt='a' },
                      rfsm.trans{ src='a', tgt='b', events={
                         function(e) if e == 'e_go' then error('cannot tell ' .. e) end end } } }""")
    sc.run()
    with pytest.raises(FsmActionError, match=r"event predicate of transition root\.a -> root\.b \(<predicate .*"
                                             r"cannot tell e_go"):
        send_run(sc, "e_go")


def test_python_predicates_and_names_together():
    root = state(trans(src="initial", tgt="a"),
                 trans(src="a", tgt="b", events=["e_exact", lambda e: e.startswith("e_err")]), a=state(), b=state())
    for event, leaf in (("e_other", "root.a"), ("e_exact", "root.b"), ("e_error_3", "root.b")):
        sc = Statechart(build(root))
        sc.run()
        assert send_run(sc, event).active_leaf == leaf


# --- the task's ctx through the coordinator ---------------------------------------------------------------
def test_hooks_of_loaded_files_and_guards_drive_the_task_through_the_task_handle(tmp_path):
    (tmp_path / "moving.lua").write_text("""
    return rfsm.state{
       entry=function() ctx:activate_cmd('+global.move') end,
       exit=function() ctx:deactivate('global.move') end,
       going = rfsm.state{ doo=function() ctx:activate('global.move'); rfsm.yield(true) end },
       rfsm.trans{ src='initial', tgt='going' },
    }""")
    (tmp_path / "chart.lua").write_text("""
    return rfsm.state{
       moving = rfsm.load('moving.lua'),
       returning = rfsm.state{ entry=function() ctx:activate_cmd('+global.back') end,
                               exit=function() ctx:activate_cmd('-global.back') end },
       done = rfsm.state{ entry=function() ctx:setFinishStatus() end },
       rfsm.trans{ src='initial', tgt='moving' },
       rfsm.trans{ src='moving', tgt='returning', events={ 'move.e_arrived' },
                   guard=function() ctx:activate_cmd('+global.move'); return true end },
       rfsm.trans{ src='returning', tgt='done', events={ function(e) return e == 'back.e_arrived' end } },
    }""")
    sc = Statechart(build(load_statechart(tmp_path / "chart.lua")))
    trace = simulate(one_joint(), 10.0, 0.01, statechart=sc)
    assert trace.error is None and trace.finished and sc.active_leaf == "root.done"
    assert sc.entered() == ["root", "moving", "moving.going", "returning", "done"]
    assert abs(trace.column("q")[-1]) < 0.02


def test_a_statechart_file_error_names_its_line_even_for_a_nested_load(tmp_path):
    (tmp_path / "bad.lua").write_text("local x = 1\nreturn rfsm.state{ a = rfsm.state{}, rfsm.trans{ src = 3 } }")
    (tmp_path / "chart.lua").write_text("return rfsm.state{ b = rfsm.load('bad.lua'), "
                                        "rfsm.trans{ src='initial', tgt='b' } }")
    with pytest.raises(FsmError, match=r"bad\.lua:2: transition in state root\.b: .*field src must be a state or "
                                       r"connector name, got int 3"):
        build(load_statechart(tmp_path / "chart.lua"))
