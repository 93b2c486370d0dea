"""etasl.fsm: each rule of rFSM's semantics, as a small statechart whose sequence of entered states
(or of hook calls) is asserted. The hooks write into a list; ``entered`` strips ``root.``."""

from __future__ import annotations

import pytest

from etasl.fsm import (FsmActionError, RecordingContext, Statechart, activate, build, conn, e_after, e_at, send,
                       state, trans)


class Log(list):
    """Hooks that append their name to this list."""

    def hook(self, name: str):
        def record(*_args):
            self.append(name)
        return record

    def state(self, name: str, *transitions, **children):
        return state(*transitions, entry=self.hook(f"entry {name}"), exit=self.hook(f"exit {name}"), **children)


def run(root, *batches: list[str]) -> Statechart:
    """Runs a statechart to idle, then sends each batch of events and runs again."""
    sc = Statechart(build(root))
    sc.run()
    for batch in batches:
        sc.send_events(*batch)
        sc.run()
    return sc


# --- entering: the root, the initial connector, composites ---------------------------------------
def test_hello_world_step_by_step_as_in_the_rfsm_manual():
    root = state(
        trans(src="initial", tgt="hello"),
        trans(src="hello", tgt="world", events=["e_done"]),
        trans(src="world", tgt="hello", events=["e_restart"]),
        hello=state(), world=state(),
    )
    sc = Statechart(build(root))
    assert sc.active_leaf is None and sc.queue == ("e_init_fsm",)
    assert sc.step() is False
    assert sc.active_leaf == "root.hello" and sc.queue == ("e_done@root.hello",)
    assert sc.step() is False
    assert sc.active_leaf == "root.world" and sc.queue == ("e_done@root.world",)
    assert sc.step() is True  # e_done@root.world enables nothing: dropped, then idle
    assert sc.active_leaf == "root.world" and sc.queue == ()
    sc.send_events("e_restart")
    sc.step()
    assert sc.active_leaf == "root.hello"
    assert sc.entered() == ["root", "hello", "world", "hello"]


def test_entering_runs_root_entry_then_the_initial_path_outermost_first():
    log = Log()
    root = log.state("root",
                     trans(src="initial", tgt="c"),
                     c=log.state("c", trans(src="initial", tgt="a"), a=log.state("a"), b=log.state("b")))
    sc = run(root)
    assert log == ["entry root", "entry c", "entry a"]
    assert sc.active_configuration() == ["root", "root.c", "root.c.a"]
    assert sc.is_active("root.c") and not sc.is_active("root.c.b")


def test_initial_connector_is_created_only_when_referenced_and_may_be_declared():
    declared = state(trans(src="initial", tgt="a"), initial=conn(), a=state())
    assert run(declared).active_leaf == "root.a"
    assert "root.initial" in build(state(trans(src="initial", tgt="a"), a=state())).nodes


def test_exit_runs_innermost_first_up_to_the_common_ancestor():
    log = Log()
    root = state(
        trans(src="initial", tgt="c"),
        trans(src="c", tgt="x", events=["e_leave"]),
        c=log.state("c", trans(src="initial", tgt="d"),
                    d=log.state("d", trans(src="initial", tgt="a"), a=log.state("a"))),
        x=log.state("x"),
    )
    sc = run(root, ["e_leave"])
    assert log == ["entry c", "entry d", "entry a", "exit a", "exit d", "exit c", "entry x"]
    assert sc.active_configuration() == ["root", "root.x"]


def test_transition_between_nested_states_keeps_the_common_ancestor_active():
    log = Log()
    root = state(
        trans(src="initial", tgt="c"),
        c=log.state("c",
                    trans(src="initial", tgt=".p.a"),
                    trans(src=".p.a", tgt=".q.b", events=["e_go"]),
                    p=log.state("p", trans(src="initial", tgt="a"), a=log.state("a")),
                    q=log.state("q", trans(src="initial", tgt="b"), b=log.state("b"))),
    )
    sc = run(root, ["e_go"])
    assert log == ["entry c", "entry p", "entry a", "exit a", "exit p", "entry q", "entry b"]
    assert sc.active_leaf == "root.c.q.b"


def test_self_transition_exits_and_reenters():
    log = Log()
    root = state(trans(src="initial", tgt="a"), trans(src="a", tgt="a", events=["e_again"]), a=log.state("a"))
    run(root, ["e_again"], ["e_again"])
    assert log == ["entry a", "exit a", "entry a", "exit a", "entry a"]


# --- events, guards, effects, priorities ---------------------------------------------------------
def test_events_are_any_of_a_list_or_a_bare_string():
    root = state(
        trans(src="initial", tgt="a"),
        trans(src="a", tgt="b", events=["e_x", "e_y"]),
        trans(src="b", tgt="a", events="e_back"),
        a=state(), b=state(),
    )
    assert run(root, ["e_y"]).active_leaf == "root.b"
    assert run(root, ["e_x"], ["e_back"]).entered() == ["root", "a", "b", "a"]
    assert run(root, ["e_other"]).active_leaf == "root.a"


def test_a_transition_without_events_needs_some_event_in_the_queue():
    root = state(trans(src="initial", tgt="a"), trans(src="a", tgt="b", guard=lambda *_: ready[0]),
                 a=state(doo=None), b=state())
    ready = [False]
    sc = run(root)  # e_done@root.a is dropped while the guard is false
    assert sc.active_leaf == "root.a"
    ready[0] = True
    sc.run()
    assert sc.active_leaf == "root.a"  # no event: nothing is tried (rFSM pitfall 5)
    sc.send_events("e_any")
    sc.run()
    assert sc.active_leaf == "root.b"


def test_guard_is_evaluated_with_the_events_and_blocks_only_when_false():
    seen = []

    def guard(tr, events):
        seen.append((tr.src.fqn, tuple(events)))
        return "e_ok" in events

    root = state(trans(src="initial", tgt="a"), trans(src="a", tgt="b", events=["e_try", "e_ok"], guard=guard),
                 trans(src="b", tgt="c", events=["e_next"], guard=lambda *_: None), a=state(), b=state(), c=state())
    sc = run(root, ["e_try"])
    assert sc.active_leaf == "root.a"
    sc.send_events("e_try", "e_ok")
    sc.run()
    assert sc.active_leaf == "root.b"
    assert seen[-1] == ("root.a", ("e_try", "e_ok"))
    sc.send_events("e_next")
    sc.run()
    assert sc.active_leaf == "root.c"  # a guard returning None (Lua nil) does not block


def test_effect_runs_after_the_exits_and_before_the_entries():
    log = Log()
    root = state(trans(src="initial", tgt="a"),
                 trans(src="a", tgt="b", events=["e"], effect=lambda fsm, tr, kind, events: log.append(
                     f"effect {kind} {tr.src.name}->{tr.target.name} {events}")),
                 a=log.state("a"), b=log.state("b"))
    run(root, ["e"])
    assert log == ["entry a", "exit a", "effect effect a->b ['e']", "entry b"]


def test_higher_priority_number_wins_then_declaration_order():
    root = state(
        trans(src="initial", tgt="a"),
        trans(src="a", tgt="b", events=["e"]),
        trans(src="a", tgt="c", events=["e"], pn=10),
        trans(src="a", tgt="d", events=["e"], pn=10),
        a=state(), b=state(), c=state(), d=state(),
    )
    assert run(root, ["e"]).active_leaf == "root.c"


def test_outer_transition_wins_over_inner_one():
    root = state(
        trans(src="initial", tgt="c"),
        trans(src="c", tgt="outer", events=["e"]),
        c=state(trans(src="initial", tgt="a"), trans(src="a", tgt="inner", events=["e"], pn=100),
                a=state(), inner=state()),
        outer=state(),
    )
    assert run(root, ["e"]).entered() == ["root", "c", "c.a", "outer"]


def test_inner_transition_fires_when_no_outer_one_is_enabled():
    root = state(
        trans(src="initial", tgt="c"),
        trans(src="c", tgt="outer", events=["e_out"]),
        c=state(trans(src="initial", tgt="a"), trans(src="a", tgt="inner", events=["e_in"]), a=state(), inner=state()),
        outer=state(),
    )
    assert run(root, ["e_in"]).entered() == ["root", "c", "c.a", "c.inner"]


# --- connectors ----------------------------------------------------------------------------------
def test_compound_transition_runs_only_when_every_segment_is_enabled():
    log = Log()
    root = state(
        trans(src="initial", tgt="a"),
        trans(src="a", tgt="j", events=["e_go"]),
        trans(src="j", tgt="b", events=["e_b"]),
        trans(src="j", tgt="c", events=["e_c"]),
        a=log.state("a"), b=log.state("b"), c=log.state("c"), j=conn(),
    )
    sc = run(root, ["e_go"])
    assert sc.active_leaf == "root.a" and log == ["entry a"]  # a is not even exited
    sc.send_events("e_go", "e_c")
    sc.run()
    assert sc.active_leaf == "root.c" and log == ["entry a", "exit a", "entry c"]


def test_connectors_as_entry_and_exit_points_of_a_composite():
    errors = state(
        trans(src="initial", tgt="software_err", events=["e_sw_err"]),
        trans(src="initial", tgt="hardware_err", events=["e_hw_err"]),
        trans(src="software_err", tgt="recovered", events=["e_recovered"]),
        trans(src="hardware_err", tgt="failed", events=["e_failed"]),
        software_err=state(), hardware_err=state(), initial=conn(), recovered=conn(), failed=conn(),
    )
    root = state(
        trans(src="initial", tgt="on"),
        trans(src="on", tgt="errors", events=["e_sw_err", "e_hw_err"]),
        trans(src=".errors.recovered", tgt="on"),
        trans(src=".errors.failed", tgt="off"),
        on=state(), off=state(), errors=errors,
    )
    assert run(root, ["e_hw_err"]).active_leaf == "root.errors.hardware_err"
    assert run(root, ["e_sw_err"], ["e_recovered"]).entered() == ["root", "on", "errors", "errors.software_err", "on"]
    assert run(root, ["e_hw_err"], ["e_failed"]).active_configuration() == ["root", "root.off"]


# --- completion events ---------------------------------------------------------------------------
def test_a_leaf_without_doo_completes_after_its_entry():
    root = state(trans(src="initial", tgt="a"), trans(src="a", tgt="b", events=["e_done"]), a=state(), b=state())
    sc = run(root)
    assert sc.entered() == ["root", "a", "b"] and sc.is_done("root.b")


def idle_forever():
    while True:
        yield True


def test_e_done_sent_from_outside_does_not_trigger_a_completion_transition():
    root = state(trans(src="initial", tgt="a"), trans(src="a", tgt="b", events=["e_done"]),
                 trans(src="b", tgt="c", events=["e_done"]), a=state(doo=idle_forever), b=state(), c=state())
    sc = run(root, ["e_done"])
    assert sc.active_leaf == "root.a"
    sc.send_events("e_done@root.a")  # the expanded name is the completion event of a
    sc.run()
    assert sc.entered() == ["root", "a", "b", "c"]


def test_e_done_is_bound_to_the_source_state_of_each_transition():
    machine = build(state(trans(src="initial", tgt="a"), trans(src="a", tgt="b", events=["e_done"]), a=state(), b=state()))
    assert machine.transitions[1].events == ("e_done@root.a",)


def test_a_composite_state_does_not_complete():
    root = state(trans(src="initial", tgt="c"), trans(src="c", tgt="x", events=["e_done"]),
                 c=state(trans(src="initial", tgt="a"), a=state()), x=state())
    machine = build(root)
    assert any("only leaf states complete" in w for w in machine.warnings)
    assert run(root).active_leaf == "root.c.a"


# --- doo -----------------------------------------------------------------------------------------
def test_doo_is_resumed_when_there_are_no_events_and_completes_the_state():
    log = Log()

    def doo(fsm, st, kind):
        log.append(f"doo 1 {st.name} {kind}")
        yield True
        log.append("doo 2")
        yield True

    root = state(trans(src="initial", tgt="a"), trans(src="a", tgt="b", events=["e_done"]), a=state(doo=doo), b=state())
    sc = Statechart(build(root))
    sc.run()
    assert log == ["doo 1 a doo"] and sc.active_leaf == "root.a"
    sc.run()
    assert log == ["doo 1 a doo", "doo 2"]
    sc.run()  # the doo returns: e_done@root.a
    assert sc.active_leaf == "root.b"


def test_doo_yielding_false_is_resumed_again_within_the_same_run():
    count = []

    def doo():
        for _ in range(5):
            count.append(1)
            yield
    root = state(trans(src="initial", tgt="a"), trans(src="a", tgt="b", events=["e_done"]), a=state(doo=doo), b=state())
    assert run(root).active_leaf == "root.b" and len(count) == 5


def test_events_preempt_a_running_doo_and_reentry_restarts_it():
    starts = []

    def doo():
        starts.append("start")
        yield from idle_forever()
    root = state(trans(src="initial", tgt="a"), trans(src="a", tgt="b", events=["e_b"]),
                 trans(src="b", tgt="a", events=["e_a"]), a=state(doo=doo), b=state())
    sc = run(root, [], ["e_b"], ["e_a"], [])
    assert sc.entered() == ["root", "a", "b", "a"] and starts == ["start", "start"]


def test_a_plain_function_doo_runs_once_then_completes():
    calls = []
    root = state(trans(src="initial", tgt="a"), trans(src="a", tgt="b", events=["e_done"]),
                 a=state(doo=lambda: calls.append("doo")), b=state())
    assert run(root).active_leaf == "root.b" and calls == ["doo"]


def test_doo_that_never_goes_idle_stops_the_statechart():
    def spin():
        while True:
            yield False
    sc = Statechart(build(state(trans(src="initial", tgt="a"), a=state(doo=spin))), max_steps=50)
    with pytest.raises(FsmActionError, match="did not become idle within 50 steps"):
        sc.run()
    assert sc.stopped


def test_events_raised_in_a_step_are_consumed_by_the_next_step():
    root = state(trans(src="initial", tgt="a"), trans(src="a", tgt="b", events=["e_go"]),
                 trans(src="b", tgt="c", events=["e_next"]),
                 a=state(), b=state(entry=send("e_next")), c=state())
    sc = Statechart(build(root))
    sc.run()
    sc.send_events("e_go")
    assert sc.step() is False and sc.active_leaf == "root.b" and "e_next" in sc.queue
    sc.step()
    assert sc.active_leaf == "root.c"


# --- step semantics ------------------------------------------------------------------------------
def test_the_events_queued_since_the_last_step_are_consumed_together_then_dropped():
    root = state(trans(src="initial", tgt="a"), trans(src="a", tgt="b", events=["e_1"]),
                 trans(src="b", tgt="c", events=["e_2"]), a=state(), b=state(), c=state())
    sc = run(root)
    sc.send_events("e_1", "e_2")
    sc.run()  # one step takes both: a -> b; e_2 is dropped with the step
    assert sc.active_leaf == "root.b"
    sc.run()
    assert sc.active_leaf == "root.b"


def test_step_n_counts_transitions():
    root = state(trans(src="initial", tgt="a"), trans(src="a", tgt="b", events=["e_done"]),
                 trans(src="b", tgt="c", events=["e_done"]), a=state(), b=state(), c=state())
    sc = Statechart(build(root))
    assert sc.step(2) is False and sc.active_leaf == "root.b"
    assert sc.step(5) is True and sc.active_leaf == "root.c"


# --- references ----------------------------------------------------------------------------------
def test_local_relative_and_absolute_references():
    def machine(target):
        return state(
            trans(src="initial", tgt="operational"),
            trans(src=".operational.motors_on.stopped", tgt="off", events=["e_off"]),
            trans(src="off", tgt=target, events=["e_on"]),
            operational=state(
                trans(src="initial", tgt="motors_on"),
                motors_on=state(trans(src="initial", tgt="stopped"), moving=state(), stopped=state())),
            off=state(),
        )
    sc = run(machine("root.operational.motors_on.moving"), ["e_off"], ["e_on"])
    assert sc.entered() == ["root", "operational", "operational.motors_on", "operational.motors_on.stopped", "off",
                            "operational", "operational.motors_on", "operational.motors_on.moving"]
    assert run(machine(".operational"), ["e_off"], ["e_on"]).active_leaf == "root.operational.motors_on.stopped"


def test_relative_initial_target_refines_the_default_entry():
    root = state(
        trans(src="initial", tgt=".operational.motors_on.moving"),
        operational=state(trans(src="initial", tgt="motors_on"),
                          motors_on=state(trans(src="initial", tgt="stopped"), moving=state(), stopped=state())),
    )
    assert run(root).active_leaf == "root.operational.motors_on.moving"


# --- time events ---------------------------------------------------------------------------------
def timed(event: str) -> tuple[Statechart, RecordingContext]:
    """A statechart a -> b on a time event, b -> a on e_back, started at clock time 0."""
    clock = RecordingContext()
    root = state(trans(src="initial", tgt="a"), trans(src="a", tgt="b", events=[event]),
                 trans(src="b", tgt="a", events=["e_back"]), a=state(), b=state())
    sc = Statechart(build(root), ctx=clock)
    sc.run()
    return sc, clock


def test_e_after_fires_once_after_the_source_state_was_entered():
    sc, clock = timed(e_after(1.5))
    for t in (0.5, 1.0, 1.5):
        clock.time = t
        sc.run()
    assert sc.active_leaf == "root.a"
    clock.time = 1.51
    sc.run()  # the timer expires after this run's step: its event is queued ...
    assert sc.queue == ("e_after(1.5)@root.a",)
    sc.run()  # ... and consumed by the next step
    assert sc.active_leaf == "root.b"
    sc.send_events("e_back")
    sc.run()  # re-entering a restarts its timer
    clock.time = 2.9
    sc.run()
    sc.run()
    assert sc.active_leaf == "root.a"
    clock.time = 3.2
    sc.run()
    sc.run()
    assert sc.entered() == ["root", "a", "b", "a", "b"]


def motor_statechart():
    """rFSM's await example: off -> on once both e_motor_on and e_checks_passed were received."""
    return state(
        trans(src="initial", tgt="notready"),
        trans(src="notready", tgt="ready", events=["e_ready"]),
        notready=state(),
        ready=state(
            trans(src="initial", tgt="off"),
            trans(src="off", tgt="on", events=["await(e_motor_on, 'e_checks_passed')"]),
            trans(src="on", tgt="off", events=["e_stop"]),
            off=state(), on=state()))


def test_await_fires_once_all_its_events_came_in_different_steps():
    waiting = [["e_ready"], ["e_motor_on"], ["e_foo"]]
    assert run(motor_statechart(), *waiting).active_leaf == "root.ready.off"
    assert run(motor_statechart(), *waiting, ["e_checks_passed"]).active_leaf == "root.ready.on"
    assert run(motor_statechart(), ["e_ready"], ["e_checks_passed", "e_motor_on"]).active_leaf == "root.ready.on"


def test_await_counts_only_what_its_source_state_saw_and_starts_afresh_on_each_visit():
    before_off = [["e_motor_on"], ["e_ready"], ["e_checks_passed"]]  # notready was active at e_motor_on
    assert run(motor_statechart(), *before_off).active_leaf == "root.ready.off"
    assert run(motor_statechart(), *before_off, ["e_motor_on"]).active_leaf == "root.ready.on"
    revisit = [*before_off, ["e_motor_on"], ["e_stop"], ["e_checks_passed"]]  # the first visit's count no more
    assert run(motor_statechart(), *revisit).active_leaf == "root.ready.off"
    assert run(motor_statechart(), *revisit, ["e_motor_on"]).active_leaf == "root.ready.on"


def test_await_from_a_connector_or_without_events_is_refused():
    from etasl.fsm import FsmModelError

    bad = state(trans(src="initial", tgt="a", events=["await(e_x, e_y)"]), a=state())
    with pytest.raises(FsmModelError, match="an await event needs a state as source, root.initial is a connector"):
        build(bad)
    with pytest.raises(FsmModelError, match="list one or more event names"):
        build(state(trans(src="initial", tgt="a"), trans(src="a", tgt="a", events=["await(e_x, )"]), a=state()))
    with pytest.raises(FsmModelError, match="an await event is written await"):
        build(state(trans(src="initial", tgt="a"), trans(src="a", tgt="a", events=["await e_x"]), a=state()))
    spaced = state(trans(src="initial", tgt="a"), trans(src="a", tgt="b", events=["await (e_x, e_y) "]),
                   a=state(), b=state())
    assert run(spaced, ["e_x"], ["e_y"]).active_leaf == "root.b"


def test_e_at_fires_once_when_the_clock_passes_its_time_in_the_source_state():
    sc, clock = timed(e_at(2.0))
    clock.time = 2.0
    sc.run()
    sc.run()
    assert sc.active_leaf == "root.a"  # not before the clock passes 2
    clock.time = 2.01
    sc.run()
    sc.run()
    assert sc.active_leaf == "root.b"
    sc.send_events("e_back")
    sc.run()  # entered again after the time: due at once
    sc.run()
    assert sc.entered() == ["root", "a", "b", "a", "b"] and e_at(2.0) == "e_at(2)"


def test_time_events_of_an_enclosing_state_fire_while_a_substate_is_active():
    clock = RecordingContext()
    root = state(trans(src="initial", tgt="c"), trans(src="c", tgt="timeout", events=["e_after(2)"]),
                 c=state(trans(src="initial", tgt="a"), trans(src="a", tgt="b", events=["e_next"]), a=state(), b=state()),
                 timeout=state())
    sc = run(root)
    sc.ctx = clock
    sc.bind(clock)
    sc.send_events("e_next")
    clock.time = 2.5
    sc.run()
    sc.run()
    assert sc.entered() == ["root", "c", "c.a", "c.b", "timeout"]


# --- hooks drive the task ------------------------------------------------------------------------
def test_entry_and_exit_actions_drive_the_context():
    ctx = RecordingContext()
    root = state(trans(src="initial", tgt="a"), trans(src="a", tgt="b", events=["e"]),
                 a=state(entry=activate("+global.a"), exit=activate("-global.a")),
                 b=state(entry=lambda fsm: fsm.ctx.set_finish_status()))
    sc = Statechart(build(root), ctx=ctx)
    sc.run()
    sc.send_events("e")
    sc.run()
    assert ctx.commands == ["+global.a", "-global.a"] and ctx.finished


def test_journal_records_events_entries_exits_and_effects():
    root = state(trans(src="initial", tgt="a"), trans(src="a", tgt="b", events=["e"], effect=lambda: None),
                 a=state(), b=state())
    sc = run(root, ["e"])
    kinds = [(r.kind, r.name) for r in sc.records("enter", "exit", "effect", "event")]
    assert kinds == [("event", "e_init_fsm"), ("enter", "root"), ("enter", "root.a"), ("event", "e_done@root.a"),
                     ("event", "e"), ("exit", "root.a"), ("effect", "transition root.a -> root.b (e)"),
                     ("enter", "root.b"), ("event", "e_done@root.b")]


# --- restoring a stored configuration (a service restart) ----------------------------------------
def test_a_restored_statechart_continues_in_its_leaf_without_running_entry_actions():
    log = Log()
    root = state(
        trans(src="initial", tgt="outer"),
        trans(src="outer", tgt="away", events=["e_leave"]),
        outer=log.state("outer", trans(src="initial", tgt="a"), trans(src="a", tgt="b", events=["e_next"]),
                        a=log.state("a"), b=log.state("b")),
        away=log.state("away"),
    )
    sc = Statechart(build(root))
    sc.restore("root.outer.b")
    assert sc.active_configuration() == ["root", "root.outer", "root.outer.b"] and log == []
    assert sc.is_done("root.outer.b")  # a leaf without doo has completed
    sc.send_events("e_leave")
    sc.run()
    assert sc.active_leaf == "root.away"
    assert log == ["exit b", "exit outer", "entry away"]


def test_restoring_a_state_that_is_not_a_leaf_is_refused():
    from etasl.fsm.errors import FsmError

    root = state(trans(src="initial", tgt="outer"), outer=state(trans(src="initial", tgt="a"), a=state()))
    with pytest.raises(FsmError, match="not a leaf"):
        Statechart(build(root)).restore("root.outer")
