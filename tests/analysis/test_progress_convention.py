"""One ``progress`` convention for the long calls (sqp_robust.common.progress): False silent,
True lines on stderr, a callable receives each line; per-item callbacks have their own names
(``mpc(on_sample=)``, ``run_sweep(on_row=)``) and their earlier form warns."""

import pytest

import sqp_robust as sr
from sqp_robust.common.progress import LineSink, progress_lines, progress_stream


@pytest.fixture(scope="module")
def slip():
    problem = sr.load_problem("slip_hopper")
    return problem, sr.solve(problem, "nominal")


def test_a_line_sink_hands_over_whole_lines():
    lines = []
    sink = LineSink(lines.append)
    sink.write("montecarlo: 10/100")
    sink.write("\rmontecarlo: 100/100\n")
    sink.write("a\nb\n")
    assert lines == ["montecarlo: 10/100", "montecarlo: 100/100", "a", "b"]
    assert not sink.isatty()


def test_the_three_values_and_a_wrong_one():
    assert progress_stream(False) is None and progress_stream(None) is None
    assert progress_lines(True) is not None
    with pytest.raises(TypeError, match="progress must be True, False or a callable"):
        progress_stream("yes")


def test_monte_carlo_and_verify_take_a_line_callable(slip, capsys):
    problem, result = slip
    lines = []
    sr.monte_carlo(problem, result, samples=20, progress=lines.append, max_traces=0)
    assert any(line.startswith("montecarlo: ") and "failed" in line for line in lines)
    verified = []
    sr.verify(problem, result, budget=6, progress=verified.append)
    assert verified and all(isinstance(line, str) for line in verified)
    err = capsys.readouterr().err                   # the progress lines did not go to stderr
    assert not any(line in err for line in lines + verified)
    sr.monte_carlo(problem, result, samples=20, progress=True, max_traces=0)
    assert "montecarlo: " in capsys.readouterr().err


def test_mpc_per_sample_callback_and_its_earlier_form(slip):
    from sqp_robust.control import mpc

    problem, _ = slip
    seen = []
    mpc(problem, samples=1, period=0.5, rti=True, on_sample=lambda b, run: seen.append(b))
    assert seen == [0]
    with pytest.warns(DeprecationWarning, match="on_sample"):
        mpc(problem, samples=1, period=0.5, rti=True, progress=lambda b, run: seen.append(b))
    assert seen == [0, 0]


def test_sweep_row_callback_and_its_earlier_form():
    from sqp_robust.analysis.sweep import run_sweep

    calls = []
    assert run_sweep([], 1, on_row=lambda row, total: calls.append(total)) == []
    with pytest.warns(DeprecationWarning, match="on_row"):
        run_sweep([], 1, progress=lambda row, total: calls.append(total))
