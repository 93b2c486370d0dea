"""The `etasl simulate` command: runs a Python spec and writes the documented trace."""

import csv
import textwrap

from etasl.cli import main

SPEC = textwrap.dedent('''
    from etasl.expr import constant

    def spec(ctx, params):
        q = ctx.variable("q", vartype="robot", initial=0.0)
        f = ctx.variable("f", vartype="feature", initial=0.0)
        ctx.constraint(name="track", expr=q - f, K=4)
        ctx.constraint(name="move", expr=f - constant(params.get("speed", 1.0)) * ctx.time, K=4)
        ctx.set_output_expression("q_twice", 2 * q)
        ctx.monitor(name="half", expr=ctx.time, upper=0.25, actionname="event", argument="e_half")
''')


def test_simulate_writes_time_variables_outputs_and_events(tmp_path, capsys):
    spec = tmp_path / "task.py"
    spec.write_text(SPEC)
    out = tmp_path / "trace.csv"
    code = main(["simulate", str(spec), "--duration", "0.5", "--dt", "0.01", "--out", str(out), "--set", "speed=0.5"])
    assert code == 0
    rows = list(csv.DictReader(out.open()))
    assert list(rows[0]) == ["time", "q", "f", "q_twice", "events"]
    assert len(rows) == 51
    first_outside = next(r for r in rows if float(r["time"]) > 0.25)
    assert [r["events"] for r in rows if r["events"]] == ["e_half"]
    assert first_outside["events"] == "e_half"
    assert abs(float(rows[-1]["f"]) - 0.5 * 0.5) < 0.01
    assert float(rows[-1]["q_twice"]) == 2 * float(rows[-1]["q"])
    assert "simulated 51 ticks" in capsys.readouterr().out


def test_a_bad_spec_is_reported_not_raised(tmp_path, capsys):
    spec = tmp_path / "bad.py"
    spec.write_text("def spec(ctx):\n    ctx.constraint(name='c', expr=ctx.time, traget=1)\n")
    assert main(["simulate", str(spec)]) == 2
    assert "unknown field 'traget'" in capsys.readouterr().err


def test_a_missing_spec_file_is_named(tmp_path, capsys):
    assert main(["simulate", str(tmp_path / "nope.py")]) == 2
    assert "nope.py: no such spec file" in capsys.readouterr().err


def test_a_broken_command_package_leaves_the_other_commands_working(monkeypatch, capsys):
    from importlib import metadata

    import etasl.cli as cli

    real = cli.plugins.entry_points
    broken = metadata.EntryPoint(name="broken", value="etasl_no_such_package:add", group=cli.COMMANDS_GROUP)
    monkeypatch.setattr(cli.plugins, "entry_points",
                        lambda group: [*real(group), broken] if group == cli.COMMANDS_GROUP else real(group))
    parser = cli.build_parser()
    assert "the commands of etasl_no_such_package:add are not available" in capsys.readouterr().err
    assert parser.parse_args(["simulate", "x.py"]).spec == ["x.py"]
    assert parser.parse_args(["serve"]).run is not None
