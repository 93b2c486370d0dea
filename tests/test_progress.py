"""The one progress display of long runs (etasl.progress, a tqdm bar): what it shows."""

import io

from etasl.context import Context
from etasl.progress import Progress
from etasl.sim import simulate


def test_the_bar_shows_its_label_the_fraction_done_and_the_message():
    stream = io.StringIO()
    with Progress("calibrate", stream) as bar:
        bar(0.25, "iteration 3")
        assert "calibrate:  25%|" in stream.getvalue() and "iteration 3" in stream.getvalue()
        bar(2.0)  # beyond the end: full, not past it
    assert stream.getvalue().rstrip("\n").endswith("calibrate: 100%|##########| 00:00, iteration 3")


def test_a_simulation_reports_its_progress_up_to_the_end():
    ctx = Context()
    q = ctx.variable("q", vartype="robot")
    ctx.constraint(name="c", expr=q - 0.5)
    fractions = []
    simulate(ctx, 2.0, 0.01, progress=fractions.append)
    assert fractions[0] == 0.0 and fractions[-1] == 1.0 and fractions == sorted(fractions)
