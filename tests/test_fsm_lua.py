"""etasl.fsm.lua_loader: rFSM's Lua syntax gives the same machine as the Python syntax, in the sandbox."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from etasl.context import Context
from etasl.fsm import FsmActionError, FsmModelError, RecordingContext, Statechart, build
from etasl.fsm.loader import load_statechart
from etasl.fsm.lua_loader import LuaStatechartLimits, load_lua_statechart
from etasl.fsm.machine import Machine, MState
from etasl.fsm.coordinator import simulate

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "fsm"


def lua(source: str, **limits) -> Machine:
    return build(load_lua_statechart(source, "test.lua", LuaStatechartLimits(**limits)))


def started(machine: Machine, *batches: list[str], ctx: RecordingContext | None = None) -> Statechart:
    sc = Statechart(machine, ctx=ctx or RecordingContext())
    sc.run()
    for batch in batches:
        sc.send_events(*batch)
        sc.run()
    return sc


def describe(machine: Machine) -> tuple:
    """The structure of a machine: its nodes with their hooks, its transitions with their fields."""
    nodes = sorted((n.fqn, type(n).__name__, tuple(h is not None for h in (n.entry, n.exit, n.doo))
                    if isinstance(n, MState) else ()) for n in machine.nodes.values())
    transitions = sorted((t.src.fqn, t.tgt.fqn, t.events or (), t.pn, t.guard is not None, t.effect is not None)
                         for t in machine.transitions)
    return nodes, transitions


def python_example() -> Machine:
    spec = importlib.util.spec_from_file_location("fsm_example_statechart", EXAMPLES / "positioning.fsm.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return build(module.statechart())


# --- the same machine ----------------------------------------------------------------------------
def test_the_lua_and_python_examples_are_the_same_machine():
    from_lua, from_python = build(load_statechart(EXAMPLES / "positioning.fsm.lua")), python_example()
    assert describe(from_lua) == describe(from_python)
    script = [["going_to_pos1.e_arrived"], ["going_to_pos2.e_arrived"], ["e_time_elapsed"],
              ["going_to_neutral.e_arrived"]]
    runs = [started(m, *script) for m in (from_lua, from_python)]
    assert runs[0].entered() == runs[1].entered() == ["root", "start", "going_to_pos1", "going_to_pos2",
                                                      "going_to_pos1", "going_to_neutral", "finish"]
    assert runs[0].ctx.commands == runs[1].ctx.commands
    assert runs[0].ctx.commands[:3] == ["+global", "+global.going_to_neutral", "-global.going_to_neutral"]
    assert runs[0].ctx.finished and runs[1].ctx.finished


def test_the_lua_example_runs_the_task_like_the_python_one():
    spec = importlib.util.spec_from_file_location("fsm_example_task", EXAMPLES / "positioning.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    traces = []
    for machine in (build(load_statechart(EXAMPLES / "positioning.fsm.lua")), python_example()):
        ctx = Context()
        module.spec(ctx)
        traces.append(simulate(ctx, 45.0, 0.01, statechart=machine))
    assert traces[0].fsm_state == traces[1].fsm_state and traces[0].events == traces[1].events
    assert traces[0].rows[-1] == traces[1].rows[-1]


def test_the_seed_listing_finishes_without_going_to_neutral():
    sc = started(build(load_statechart(EXAMPLES / "seed_section3.fsm.lua")), ["going_to_pos1.e_arrived"],
                 ["e_time_elapsed"])
    assert sc.entered() == ["root", "start", "going_to_pos1", "going_to_pos2", "going_to_neutral", "finish"]
    assert sc.ctx.finished


# --- the rFSM syntax -----------------------------------------------------------------------------
def test_aliases_bare_events_connectors_and_relative_references():
    machine = lua("""
        local rfsm = require('rfsm')
        return rfsm.csta {
            rfsm.transition{ src='initial', tgt='.c.b' },
            rfsm.trans{ src='.c.b', tgt='j', events='e_go' },
            rfsm.trans{ src='j', tgt='d', events={'e_go'}, pn=2 },
            rfsm.trans{ src='j', tgt='c' },
            c = rfsm.state{ rfsm.trans{src='initial', tgt='a'}, a = rfsm.sista{}, b = rfsm.state{} },
            d = rfsm.state{},
            j = rfsm.connector{},
        }""")
    sc = started(machine)
    assert sc.active_leaf == "root.c.b"
    sc.send_events("e_go")
    sc.run()
    assert sc.entered() == ["root", "c", "c.b", "d"]
    assert list(machine.root.children) == ["initial", "c", "j", "d"]  # by first mention


def test_lua_hooks_guards_effects_doo_and_events():
    machine = lua("""
        local log = {}
        return rfsm.state {
            rfsm.trans{ src='initial', tgt='a' },
            rfsm.trans{ src='a', tgt='b', events={'e_done'},
                        effect=function(fsm, tr, kind, events) ctx:activate_cmd('+effect.' .. tr.src._id .. '.' .. events[1]) end },
            rfsm.trans{ src='b', tgt='c', events={'e_x'}, guard=function(tr, events) return false end },
            rfsm.trans{ src='b', tgt='d', events={'e_x'}, guard=function() end },
            rfsm.trans{ src='d', tgt='e', events={rfsm.e_after(1.5)} },
            a = rfsm.state{ doo=function(fsm, state, kind)
                    ctx:activate_cmd('+doo.' .. state._fqn .. '.' .. kind)
                    rfsm.yield(true)
                    ctx.activate_cmd('+doo.again')
                end },
            b = rfsm.state{ entry=function(fsm) rfsm.send_events(fsm, 'e_x') end },
            c = rfsm.state{}, d = rfsm.state{ entry=function() ctx:activate('global.d') end },
            e = rfsm.state{ entry=function() ctx:setFinishStatus() end },
        }""")
    ctx = RecordingContext()
    sc = started(machine, ctx=ctx)
    assert sc.active_leaf == "root.a" and ctx.commands == ["+doo.root.a.doo"]
    sc.run()
    assert sc.active_leaf == "root.d"
    assert ctx.commands == ["+doo.root.a.doo", "+doo.again", "+effect.a.e_done@root.a", "+global.d"]
    ctx.time = 2.0
    sc.run()
    sc.run()
    assert sc.active_leaf == "root.e" and ctx.finished


# --- sandbox -------------------------------------------------------------------------------------
@pytest.mark.parametrize("code", ["os.exit(1)", "io.open('/etc/passwd')", "load('return 1')()",
                                  "debug.sethook()", "require('os')", "python.eval('1')"])
def test_the_statechart_sandbox_has_no_access_to_the_machine(code):
    with pytest.raises(FsmModelError, match=r"test\.lua:1:"):
        lua(code + "\nreturn rfsm.state{ rfsm.trans{src='initial', tgt='a'}, a=rfsm.state{} }")


def test_an_endless_loop_is_stopped_at_load_and_in_a_hook():
    with pytest.raises(FsmModelError, match="instruction limit of 100,000 Lua instructions was exceeded"):
        lua("while true do end", load_instructions=100_000)
    machine = lua("""return rfsm.state{ rfsm.trans{src='initial', tgt='a'},
                     a=rfsm.state{ entry=function() while true do end end } }""", hook_instructions=100_000)
    with pytest.raises(FsmActionError, match=r"entry of state root\.a raised LuaError: .*instruction limit"):
        started(machine)


def test_the_lua_memory_is_capped():
    with pytest.raises(FsmModelError, match="memory limit of 16 MiB"):
        lua("local t = {} for i = 1, 1e8 do t[i] = string.rep('x', 100) .. i end", max_memory=16 * 2**20)


# --- errors --------------------------------------------------------------------------------------
def test_a_transition_to_an_unknown_state_names_the_state():
    with pytest.raises(FsmModelError, match=r"in state root\.c: unknown target 'missing'"):
        lua("""return rfsm.state{ rfsm.trans{src='initial', tgt='c'},
                  c=rfsm.state{ rfsm.trans{src='initial', tgt='missing'}, a=rfsm.state{} } }""")


def test_model_mistakes_in_lua_are_named():
    with pytest.raises(FsmModelError, match="must return the root state .* it returned a number"):
        lua("return 3")
    with pytest.raises(FsmModelError, match=r"state root: element 1 of its list part is an rfsm.state without a name"):
        lua("return rfsm.state{ rfsm.state{} }")
    with pytest.raises(FsmModelError, match=r"transition in state root: .*field src"):
        lua("return rfsm.state{ rfsm.trans{tgt='a'}, a=rfsm.state{} }")
    with pytest.raises(FsmModelError, match=r"test\.lua:1: .*Lua syntax error"):
        lua("return rfsm.state{ a = }")
    with pytest.raises(FsmModelError, match="only available while the statechart runs"):
        lua("ctx:activate_cmd('+global')")


def test_suspicious_fields_are_warnings():
    machine = lua("""return rfsm.state{ rfsm.trans{src='initial', tgt='a', event={'e'}},
                        a=rfsm.state{ entyr=function() end }, dbg=true }""")
    assert any("field 'event' has no meaning, did you mean 'events'?" in w for w in machine.warnings)
    assert any("state root.a: the function in field 'entyr' is not a hook" in w for w in machine.warnings)


def test_an_error_in_a_lua_entry_stops_the_statechart_with_file_and_line():
    machine = lua("""return rfsm.state{
        rfsm.trans{src='initial', tgt='a'},
        a=rfsm.state{ entry=function() local x = nil; return x.field end } }""")
    with pytest.raises(FsmActionError, match=r"entry of state root\.a raised LuaError: test\.lua:3: attempt to index"):
        started(machine)


def test_a_python_error_behind_ctx_is_reported_as_it_is():
    ctx = Context()
    machine = lua("""return rfsm.state{ rfsm.trans{src='initial', tgt='a'},
                       a=rfsm.state{ entry=function() ctx:activate_cmd('+global.nothing') end } }""")
    trace = simulate(ctx, 0.1, 0.01, statechart=machine)
    assert "entry of state root.a raised SpecError: unknown group 'global.nothing'" in trace.error


def test_the_seed_example_written_entirely_in_lua():
    from etasl.specfile import load_spec_files

    ctx = load_spec_files([EXAMPLES / "positioning.lua"])
    sc = Statechart(build(load_statechart(EXAMPLES / "positioning.fsm.lua")))
    trace = simulate(ctx, 45.0, 0.01, statechart=sc)
    assert trace.error is None and trace.finished and sc.active_leaf == "root.finish"
    assert [e for e in trace.events if e] == ["going_to_pos1.e_arrived", "going_to_pos2.e_arrived",
                                             "going_to_pos1.e_arrived", "going_to_pos2.e_arrived", "e_time_elapsed",
                                             "going_to_neutral.e_arrived"]


def test_etasl_simulate_task_lua_with_fsm_lua(tmp_path, capsys):
    from etasl.cli import main

    out = tmp_path / "trace.csv"
    assert main(["simulate", str(EXAMPLES / "positioning.lua"), "--fsm", str(EXAMPLES / "positioning.fsm.lua"),
                 "--duration", "45", "--out", str(out)]) == 0
    assert "statechart in root.finish" in capsys.readouterr().out
    lines = out.read_text().splitlines()
    assert lines[-2].endswith("going_to_neutral.e_arrived,root.going_to_neutral") and lines[-1].endswith(",,root.finish")


def test_rfsm_await_in_lua():
    machine = lua("""
        local rfsm = require("rfsm")
        require("rfsm_await")
        return rfsm.state {
            off = rfsm.state{}, on = rfsm.state{},
            rfsm.trans{ src='initial', tgt='off' },
            rfsm.trans{ src='off', tgt='on', events={ "await('e_motor_on', 'e_checks_passed')" } },
        }""")
    assert started(machine, ["e_motor_on"]).active_leaf == "root.off"
    assert started(machine, ["e_motor_on"], ["e_foo"], ["e_checks_passed"]).active_leaf == "root.on"


def test_requiring_an_rfsm_module_by_its_old_name_also_makes_its_global():
    # rFSM's modules were Lua 5.1 modules until 2024: statecharts of that time require "rfsm_timeevent"
    # and then use the global rfsm_timeevent (rFSMGui writes them so)
    clock = RecordingContext()
    machine = lua("""
        require "rfsm"
        require "rfsm_timeevent"
        now = 0
        rfsm_timeevent.set_gettime_hook(function() return now, 0 end)
        rfsm_emem = "mine"
        require "rfsm_emem"
        assert(rfsm_emem == "mine")   -- a global the file made stays
        return rfsm.state {
            waiting = rfsm.state{}, failed = rfsm.state{},
            rfsm.trans{ src='initial', tgt='waiting' },
            rfsm.trans{ src='waiting', tgt='failed', events={ "e_after(10)" } },
        }""")
    sc = started(machine, ctx=clock)
    assert sc.active_leaf == "root.waiting"
    sc.machine.host.sandbox.globals.now = 11
    sc.run()
    sc.run()
    assert sc.active_leaf == "root.failed"


def test_rfsm_time_events_in_lua():
    clock = RecordingContext()
    machine = lua("""
        local rfsm = require("rfsm")
        local te = require("rfsm_timeevent")
        return rfsm.state {
            a = rfsm.state{}, b = rfsm.state{}, c = rfsm.state{},
            rfsm.trans{ src='initial', tgt='a' },
            rfsm.trans{ src='a', tgt='b', events={ te.e_at(1) } },
            rfsm.trans{ src='b', tgt='c', events={ rfsm.e_after(0.5) } },
        }""")
    sc = started(machine, ctx=clock)
    for t, leaf in ((0.9, "root.a"), (1.1, "root.b"), (1.5, "root.b"), (1.7, "root.c")):
        clock.time = t
        sc.run()
        sc.run()
        assert sc.active_leaf == leaf, t
