"""The 3-D snapshot's forward kinematics (NumPy, from the URDF) against the generated 3-D
dynamics' foot positions, and the 3-D snapshot figure."""

import struct

import numpy as np

from sqp_robust.analysis import pose3d
from sqp_robust.model import read_urdf
from tests.rigid3d_cases import SOLO_POINTS, solo
from tests.urdf_cases import SOLO_URDF

FEET = tuple(name for name, _ in SOLO_POINTS[:4])


def test_link_origins_match_the_generated_point_positions():
    """Every foot frame's origin (and the offset point on HR_LOWER_LEG) at random
    configurations: the URDF's forward kinematics here against rigid3d's generated code."""
    _, fns = solo()
    robot = read_urdf(SOLO_URDF)
    rng = np.random.default_rng(5)
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, 18)
        q[4] = rng.uniform(-1.4, 1.4)
        poses = pose3d.link_poses(robot, q)
        ours = np.array([poses[f][0] for f in FEET])
        position, rotation = poses["HR_LOWER_LEG"]
        offset = position + rotation @ np.array(SOLO_POINTS[4][1])
        theirs = fns.point_positions(q)
        assert np.abs(ours - theirs[:4]).max() < 1e-14
        assert np.abs(offset - theirs[4]).max() < 1e-14


def test_snapshot_figure_draws_a_png_within_the_pixel_limit():
    from sqp_robust.plotting.snapshots3d import snapshots_3d

    robot = read_urdf(SOLO_URDF)
    q = np.zeros((3, 18))
    q[:, 2] = (0.35, 0.3, 0.25)
    q[:, 3] = (0.0, 0.2, 0.4)
    frames = pose3d.snapshots_of(robot, [0.0, 0.1, 0.2], q, FEET, count=3)
    assert len(frames) == 3 and frames[0].segments.shape == (12, 2, 3)
    np.testing.assert_allclose(frames[0].box.mean(axis=0), q[0, :3], atol=1e-15)
    data = snapshots_3d(frames, "test")
    width, height = struct.unpack(">II", data[16:24])
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and max(width, height) <= 2000
