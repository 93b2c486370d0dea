"""What the fuzz tests (tests/test_fuzz.py, benchmarks/fuzz.py) found, each as a plain regression test.

Each test is the smallest input found for one failure and failed on the code before its fix. Those
marked ``xfail`` are failures in etasl/lua (or the core functions it calls) whose fix is pending;
``strict``, so that the fix makes them fail until the mark and their entry in
``test_fuzz.KNOWN_OPEN`` are removed.
"""

from __future__ import annotations

import json
import math
import re

import pytest

from etasl.context import Context
from etasl.document import dumps, from_document, loads, to_document
from etasl.errors import SerializationError, SpecError
from etasl.fsm import FsmActionError, RecordingContext, Statechart, build, state, trans
from etasl.fsm.errors import FsmError, FsmModelError
from etasl.fsm.loader import load_statechart
from etasl.fsm.lua_loader import load_lua_statechart
from etasl.lua import load_lua_files
from estimator_examples import example
from test_fuzz import BUILT_STATECHARTS

CHART = 'return rfsm.state{ a = rfsm.state{}, rfsm.trans{ src = "initial", tgt = "a" } }\n'


def one_joint() -> Context:
    ctx = Context()
    q = ctx.variable("q", "robot", initial=0.2)
    ctx.constraint(name="c", expr=q, target=0.5)
    return ctx


# --- spec documents --------------------------------------------------------------------------------


def test_a_graph_symbol_whose_kind_is_an_array_is_refused_naming_the_symbol():
    # it raised TypeError: unhashable type: 'list'
    doc = to_document(one_joint())
    doc["graph"]["symbols"][1] = [["variable"], "q"]
    with pytest.raises(SerializationError, match=r"graph\.symbols\[1\]: a symbol is \[\"variable\", name\]"):
        from_document(doc)


@pytest.mark.parametrize("default", [math.inf, math.nan])
def test_an_input_default_that_is_not_finite_is_refused_when_the_channel_is_created(default):
    # dumps wrote it, and loads refused the document dumps had written; now the builder refuses it
    ctx = one_joint()
    with pytest.raises(SpecError, match=r"input channel 'speed': the default must be finite"):
        ctx.create_input_channel_scalar("speed", default)


def test_a_default_K_that_is_not_finite_is_refused_when_the_document_is_written():
    # as above: a Lua spec's ctx.defaultK = 1/0 gave a document that loads refused
    ctx = one_joint()
    ctx.defaultK = math.inf
    with pytest.raises(SerializationError, match=r"defaultK: the context holds inf; a spec document holds a finite"):
        dumps(ctx)


@pytest.mark.parametrize("counter", [-math.inf, math.nan, 1.5])
def test_a_default_name_counter_that_is_not_an_integer_is_refused_when_the_document_is_written(counter):
    # inf raised OverflowError, NaN ValueError, and 1.5 was written as 1
    ctx = one_joint()
    ctx.defaultname_counter = counter
    with pytest.raises(SerializationError, match=r"defaultname_counter: the context holds .*; a spec document holds an "
                                                 r"integer here"):
        dumps(ctx)


def test_a_whole_float_priority_is_still_written_as_an_integer():
    ctx = one_joint()
    ctx.defaultpriority = 1.0
    assert to_document(ctx)["defaults"]["priority"] == 1
    assert from_document(to_document(ctx)).defaultpriority == 1


# --- statechart files ------------------------------------------------------------------------------


def test_a_statechart_file_that_is_not_utf8_is_an_fsm_error_naming_the_file_and_byte(tmp_path):
    # it raised UnicodeDecodeError
    path = tmp_path / "chart.lua"
    path.write_bytes(CHART.encode()[:10] + b"\xc3(" + CHART.encode()[10:])
    with pytest.raises(FsmError, match=r"chart\.lua: not UTF-8 text \(invalid continuation byte at byte 10\)"):
        load_statechart(path)


@pytest.mark.parametrize("call, count", [("ctx:activate_cmd()", 0), ('ctx:activate_cmd("+global.a", "-global.b")', 2)])
def test_activate_cmd_in_a_hook_takes_one_command(call, count):
    # the task's activate_cmd was called with the hook's arguments: TypeError (missing / too many arguments)
    source = f'return rfsm.state{{ a = rfsm.state{{ entry = function() {call} end }}, ' \
             'rfsm.trans{ src = "initial", tgt = "a" } }'
    chart = Statechart(build(load_lua_statechart(source, "chart.lua")), ctx=RecordingContext())
    with pytest.raises(FsmActionError) as info:
        chart.run()
    message = str(info.value)
    assert f"ctx:activate_cmd() takes one command (e.g. '+global.moving'), got {count} arguments" in message
    assert "TypeError" not in message


NESTED, CHAIN, LADDER = (BUILT_STATECHARTS[k] for k in ("nested", "chain", "ladder"))


def test_states_nested_2000_deep_are_refused_naming_the_limit():
    # RecursionError while the file's tables were converted
    with pytest.raises(FsmModelError, match=r"chart\.lua: state root\.x\.x.*: states nest more than 100 deep"):
        load_lua_statechart(NESTED.format(n=2000), "chart.lua")


def test_a_python_statechart_nested_2000_deep_is_refused_by_build():
    # RecursionError in build()
    model = state(trans(src="initial", tgt="x"), x=state())
    for _ in range(2000):
        model = state(trans(src="initial", tgt="x"), x=model)
    with pytest.raises(FsmModelError, match="states nest more than 100 deep"):
        build(model)


def test_states_nested_99_deep_still_run():
    chart = Statechart(build(load_lua_statechart(NESTED.format(n=98), "chart.lua")), ctx=RecordingContext())
    chart.run()
    assert chart.active_leaf == "root" + ".x" * 98


def test_a_chain_of_2000_connectors_is_refused_when_built():
    # the step's search recursed through the chain: FsmActionError (RecursionError) when it ran
    with pytest.raises(FsmModelError, match=r"a compound transition from root\.initial through it has more than 100 "
                                            r"segments"):
        build(load_lua_statechart(CHAIN.format(n=2000), "chart.lua"))


def test_a_ladder_of_30_connectors_is_refused_when_built():
    # a step tried all 2**30 paths through the connectors: the statechart hung on the first event
    with pytest.raises(FsmModelError, match=r"root\.a: its compound transitions branch into more than 10,000 "
                                            r"transitions to try"):
        build(load_lua_statechart(LADDER.format(n=30), "chart.lua"))


def test_a_ladder_of_10_connectors_still_runs():
    chart = Statechart(build(load_lua_statechart(LADDER.format(n=10), "chart.lua")), ctx=RecordingContext())
    chart.run()
    chart.send_events("e1", "e2")
    chart.run()
    assert chart.active_leaf == "root.b"


def test_a_statechart_file_of_30000_states_is_refused_while_it_is_read():
    # it took 4 s to read (and a step's work grows with it): a statechart has at most 10,000 nodes
    wide = ("local r = { rfsm.trans{ src = 'initial', tgt = 's1' } }\nfor i = 1, 30000 do r['s' .. i] = "
            "rfsm.state{} end\nreturn rfsm.state(r)")
    with pytest.raises(FsmModelError, match="the statechart has more than 20,000 states, connectors, transitions"):
        load_lua_statechart(wide, "chart.lua")


# --- Lua task files (fix pending in etasl/lua) ------------------------------------------------------

LEAKED_FROM_LIBRARY_CALLS = [
    ('Constant("x")', "ValueError"),
    ('ctx:createInputChannelScalar("speed", "fast")', "ValueError"),
    ('Frame("x")', "NotImplementedError"),
    ("cached()", "IndexError"),
    ("is_constant(1)", "AttributeError"),
    ("get_duration()", "AttributeError"),
]


@pytest.mark.parametrize("call, python_error", LEAKED_FROM_LIBRARY_CALLS)
def test_a_library_call_with_wrong_arguments_is_explained_not_passed_on_as_a_python_error(tmp_path, call,
                                                                                        python_error):
    path = tmp_path / "task.lua"
    path.write_text(f'require("context")\nlocal x = {call}\n')
    with pytest.raises(SpecError) as info:
        load_lua_files([path])
    message = str(info.value)
    assert message.startswith(f"{path}:2: "), message
    assert python_error not in message, message


@pytest.mark.xfail(strict=True, reason="a tail call leaves no spec frame on the stack, so the sandbox's message "
                                       "handler finds no line (fix pending in etasl/lua)")
def test_an_error_in_a_tail_call_names_the_line_of_the_call(tmp_path):
    path = tmp_path / "task.lua"
    path.write_text('require("context")\nreturn ctx:deactivate("q")\n')
    with pytest.raises(SpecError) as info:
        load_lua_files([path])
    assert re.match(rf"{re.escape(str(path))}:2: unknown group 'q'", str(info.value)), str(info.value)


def test_a_string_with_a_lone_surrogate_is_refused_naming_its_place():
    # found by benchmarks/fuzz.py: a JSON "\ud800" escape as a variable's weight raised UnicodeEncodeError
    ctx = Context()
    example("table").table_model(ctx)
    document = json.loads(dumps(ctx))
    document["variables"][-1]["weight"] = "\ud800"
    last = len(document["variables"]) - 1
    with pytest.raises(SerializationError, match=re.escape(f"variables[{last}].weight: the string '\\ud800' is "
                                                           "not valid Unicode (a lone surrogate)")):
        loads(json.dumps(document))
