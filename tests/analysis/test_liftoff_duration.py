"""The load-based liftoff criterion of the MuJoCo replays (``ContactSettings.liftoff_duration``,
``Replay3dSettings.liftoff_duration``; docs/notes/2026-12-25-mujoco-3d-counts.md): a planted
foot's loss of contact is a liftoff only after ⌈duration / h⌉ steps without contact in a row.
On synthetic contact traces (no MuJoCo needed) and on the 3-D replay's labels of a sensor
record built by hand."""

from dataclasses import replace

import numpy as np
import pytest

from sqp_robust.analysis import mujoco_replay as mr
from sqp_robust.analysis import mujoco_replay3d as mr3


def _runs_by_loop(found, carry):
    """The runs without contact step by step (the independent formulation)."""
    out = np.zeros(found.shape, dtype=int)
    for a in range(found.shape[0]):
        for f in range(found.shape[2]):
            run = carry[a, f]
            for n in range(found.shape[1]):
                run = 0 if found[a, n, f] else run + 1
                out[a, n, f] = run
    return out


def _flicker_trace(steps=120):
    """Foot 0 down throughout but for one-step gaps at 10 and 20, a 3-step gap at 30–32 and a
    real liftoff from step 60; foot 1 never down before step 40, then down."""
    found = np.ones((1, steps, 2), dtype=bool)
    found[0, [10, 20], 0] = False
    found[0, 30:33, 0] = False
    found[0, 60:, 0] = False
    found[0, :40, 1] = False
    return found


def test_gap_runs_of_a_synthetic_trace_and_across_segments():
    found = _flicker_trace()
    runs = mr.contact_gap_runs(found)
    np.testing.assert_array_equal(runs, _runs_by_loop(found, np.zeros((1, 2), dtype=int)))
    assert runs[0, 10, 0] == 1 and runs[0, 11, 0] == 0 and runs[0, 32, 0] == 3
    assert runs[0, 63, 0] == 4 and runs[0, 39, 1] == 40 and runs[0, 40, 1] == 0
    for cut in (1, 31, 61):                  # two segments, the run carried
        first = mr.contact_gap_runs(found[:, :cut])
        second = mr.contact_gap_runs(found[:, cut:], first[:, -1])
        np.testing.assert_array_equal(np.concatenate([first, second], axis=1), runs)
    rng = np.random.default_rng(0)           # random traces, random carries
    found = rng.random((3, 200, 2)) < 0.7
    carry = rng.integers(0, 5, (3, 2))
    np.testing.assert_array_equal(mr.contact_gap_runs(found, carry), _runs_by_loop(found, carry))


def test_liftoff_steps_from_the_duration():
    assert mr.liftoff_steps(None, 5e-5) == 1
    assert mr.liftoff_steps(2e-4, 5e-5) == 4
    assert mr.liftoff_steps(2.01e-4, 5e-5) == 5
    assert mr.liftoff_steps(1e-6, 5e-5) == 1
    for bad in (0.0, -1e-4, float("nan")):
        with pytest.raises(ValueError, match="liftoff_duration"):
            mr.liftoff_steps(bad, 5e-5)


H = 1e-4
SETTINGS = mr3.Replay3dSettings(impact_window=1e-3)       # 10 steps


def _labelled(found, settings):
    """The 3-D labels of a record whose contact sensors follow ``found`` (S, 2), 10 N load."""
    rec = np.zeros((found.shape[0], 2, mr3.SENSOR_WIDTH))
    rec[:, :, 0] = found
    rec[:, :, 1] = 10.0 * found
    out = mr3._Outcome.start(1, 2)
    mr3._label(out, 0, rec, H, (0, 1), ("A", "B"), settings)
    return out.failure[0], out.when[0]


def test_3d_labels_ignore_flickers_shorter_than_the_duration():
    """One-step and 3-step losses of contact of the planted foot A: ``A_liftoff`` at the first
    (step 10… is in A's impact window: the first outside it is step 20) without a duration; with
    4 steps (4e-4 s at 1e-4 s) at the real liftoff's fourth step (63), and with 3 steps at the
    3-step gap's third (32)."""
    found = np.zeros((120, 2), dtype=bool)
    found[:, 0] = _flicker_trace()[0, :, 0]
    found[:5, 0] = False                     # A's first contact at step 5
    found[40:, 1] = True
    assert _labelled(found, SETTINGS) == ("A_liftoff", pytest.approx(20 * H))
    long = replace(SETTINGS, liftoff_duration=4 * H)
    assert _labelled(found, long) == ("A_liftoff", pytest.approx(63 * H))
    assert _labelled(found, replace(SETTINGS, liftoff_duration=3 * H)) == \
        ("A_liftoff", pytest.approx(32 * H))
    found[60:, 0] = True                     # no real liftoff: the flickers alone pass
    assert _labelled(found, long) == (None, pytest.approx(np.nan, nan_ok=True))
    assert _labelled(found, SETTINGS)[0] == "A_liftoff"
