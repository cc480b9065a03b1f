"""The 3-D MuJoCo replay's labels (issue 35, item 6): the labelling of a sensor record built
by hand, and the parameter targets of the Solo-12 3-D landing's uncertain parameters."""

import numpy as np
import pytest
import sympy as sp

from sqp_robust.analysis import mujoco_replay3d as mr3
from sqp_robust.analysis import mujoco_solo3d as ms
from sqp_robust.model import LinkMass, Parameter, Payload

H = 1e-4
SETTINGS = mr3.Replay3dSettings(impact_window=1e-3)       # 10 steps


def _record(steps: int = 100, feet: int = 2) -> np.ndarray:
    rec = np.zeros((steps, feet, mr3.SENSOR_WIDTH))
    rec[:, :, 3] = 0.0
    return rec


def _touch(rec, foot, start, normal=10.0, tangential=0.0, speed=0.0):
    rec[start:, foot, 0] = 1.0
    rec[start:, foot, 1] = normal
    rec[start:, foot, 2] = tangential
    rec[start:, foot, 7] = speed


def _labelled(rec, rank, settings=SETTINGS):
    out = mr3._Outcome.start(1, rec.shape[1])
    mr3._label(out, 0, rec, H, rank, ("A", "B"), settings)
    return out.failure[0], out.when[0], out


def test_planned_touchdowns_in_order_are_no_failure():
    rec = _record()
    _touch(rec, 0, 20)
    _touch(rec, 1, 40)
    label, when, out = _labelled(rec, (0, 1))
    assert label is None and np.isnan(when)
    np.testing.assert_allclose(out.touch[0], (20 * H, 40 * H))
    np.testing.assert_allclose(out.impulse[0, 0], (10.0 * 10 * H, 0.0))


@pytest.mark.parametrize("case,expected,at", [
    ("order", "unplanned_contact", 20), ("never", "unplanned_contact", 40),
    ("missed", "missed_touchdown", 99), ("lift", "A_liftoff", 50),
    ("slip", "A_slip", 60), ("impact", "impact_slip", 35)])
def test_each_failure_label_at_its_first_step(case, expected, at):
    rec = _record()
    rank = (0, 1)
    if case == "order":                 # B (planned second) first
        _touch(rec, 1, 20)
        _touch(rec, 0, 40)
    elif case == "never":               # B never planned down
        _touch(rec, 0, 20)
        _touch(rec, 1, 40)
        rank = (0, None)
    elif case == "missed":
        _touch(rec, 0, 20)
    else:
        _touch(rec, 0, 20)
        _touch(rec, 1, 45)
        if case == "lift":
            rec[50:, 0, 0] = 0.0
        elif case == "slip":
            rec[60:, 0, 7] = 0.05
        else:                           # moving right after the impact window
            rec[35:, 0, 7] = 0.05
    label, when, _ = _labelled(rec, rank)
    assert label == expected and when == pytest.approx(at * H)


def test_force_ratio_flags_an_impulse_outside_the_cone():
    rec = _record()
    _touch(rec, 0, 20, normal=10.0, tangential=6.0)
    _touch(rec, 1, 40)
    assert _labelled(rec, (0, 1))[0] is None
    sticking = mr3.Replay3dSettings(impact_window=1e-3, force_ratio=0.5)
    label, when, out = _labelled(rec, (0, 1), sticking)
    assert label == "impact_slip" and when == pytest.approx(30 * H)
    assert out.impulse[0, 0, 1] / out.impulse[0, 0, 0] == pytest.approx(0.6)


@pytest.mark.parametrize("tangent,cone,pyramid", [
    ((4.0, 0.0), None, "impact_slip"),       # along a facet's normal: ratio 0.4, facet 0.354
    ((3.0, 3.0), None, None),                # towards the pyramid's edge: 0.424 in both
    ((0.0, 5.5), "impact_slip", "impact_slip")])
def test_pyramid_is_the_cones_inscribed_4_facet_pyramid(tangent, cone, pyramid):
    rec = _record()
    _touch(rec, 0, 20)
    rec[20:, 0, 2:4] = tangent
    _touch(rec, 1, 40)
    ratio = dict(impact_window=1e-3, force_ratio=0.5)
    assert _labelled(rec, (0, 1), mr3.Replay3dSettings(**ratio))[0] == cone
    assert _labelled(rec, (0, 1), mr3.Replay3dSettings(pyramid=True, **ratio))[0] == pyramid


def test_contact_frame_of_a_sphere_on_the_floor_has_world_tangents():
    """The pyramid's facets are the contact frame's axes only if MuJoCo's frame of a sphere
    on the plane floor has its tangents along world x and y (here: y, −x)."""
    mujoco = pytest.importorskip("mujoco")
    mj = mujoco.MjModel.from_xml_string(
        '<mujoco><option cone="elliptic"/><worldbody><geom type="plane" size="5 5 .1"/>'
        '<body pos="0.3 -0.2 0.0009"><freejoint/><geom type="sphere" size="0.001" '
        'mass="1"/></body></worldbody></mujoco>')
    data = mujoco.MjData(mj)
    data.qvel[:3] = (0.5, 0.2, -1.0)
    mujoco.mj_forward(mj, data)
    assert data.ncon == 1
    frame = data.contact.frame[0].reshape(3, 3)
    np.testing.assert_allclose(np.abs(frame), [[0, 0, 1], [0, 1, 0], [1, 0, 0]], atol=1e-15)


def test_step_inputs_follow_the_plan_by_time():
    from sqp_robust.replays.plan import ReplayPlan

    plan = ReplayPlan(("a", "b"), (2, 1), (0.1, 0.2), (np.array([[1.0], [2.0]]), np.array([[3.0]])),
                      np.zeros(2))
    u = mr3.step_inputs(plan, 0.05)
    assert u.shape == (8, 1)
    np.testing.assert_array_equal(u[:, 0], [1, 1, 2, 2, 3, 3, 3, 3])


def test_mode_step_inputs_clamp_the_time_into_the_modes_interval():
    from sqp_robust.replays.plan import ReplayPlan

    plan = ReplayPlan(("a", "b"), (2, 1), (0.1, 0.2), (np.array([[1.0], [2.0]]), np.array([[3.0]])),
                      np.zeros(2))
    np.testing.assert_array_equal(mr3.mode_step_inputs(plan, 0, 0.05)[:, 0],
                                  [1, 1, 2, 2, 2, 2, 2, 2])      # its last input held
    np.testing.assert_array_equal(mr3.mode_step_inputs(plan, 1, 0.05)[:, 0], [3] * 8)
    found = np.zeros((8, 3), dtype=bool)
    found[5:, 2], found[3:, 0] = True, True
    assert mr3._switch_step(found, (4, None, 7), 0) == 3       # the first touchdown: rank 4
    assert mr3._switch_step(found, (4, None, 7), 1) == 5
    assert mr3._switch_step(found, (4, None, 7), 2) is None


def test_parameter_targets_of_the_landing():
    y = sp.Symbol("y_payload")
    uncertain = [LinkMass("base_link", "m_base"), Payload("base_link", "m_payload",
                                                          at=(0.05, y, 0.04), nominal=0.3),
                 Parameter("y_payload", nominal=0.04), Parameter("h")]
    targets = ms.parameter_targets(uncertain)
    assert targets == (ms.ParameterTarget("mass", "base_link"),
                       ms.ParameterTarget("mass", "payload0"),
                       ms.ParameterTarget("position", "payload0", 1), ms.ParameterTarget("ground"))
    assert ms.payloads_of(uncertain) == (("base_link", "payload0", (0.05, 0.04, 0.04), 0.3),)
    with pytest.raises(ValueError, match="no MuJoCo counterpart"):
        ms.parameter_targets([Parameter("stiffness")])
