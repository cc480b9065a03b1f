"""The verifier's pattern search where some poll values are non-finite (a sample whose
replay could not be evaluated): the differences use the finite pairs, without warnings."""
import warnings

import numpy as np

from sqp_robust.analysis.pattern_search import _differences


def test_non_finite_poll_pairs_are_masked_without_a_warning():
    basis = np.eye(3)
    plus = np.array([1.5, np.inf, np.inf])
    minus = np.array([0.5, -np.inf, np.inf])     # inf − inf and inf + (−inf) in the old code
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        g, c, step = _differences(np.concatenate([plus, minus]), 1.0, 0.5, basis)
    np.testing.assert_allclose(g, [1.0, 0.0, 0.0])
    np.testing.assert_allclose(c, [0.0, 0.0, 0.0])
    assert np.all(np.isfinite(step))


def test_a_non_finite_centre_value_masks_the_curvatures_without_a_warning():
    plus, minus = np.array([1.5, 2.0]), np.array([0.5, np.inf])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        g, c, step = _differences(np.concatenate([plus, minus]), np.inf, 0.5, np.eye(2))
    np.testing.assert_allclose(g, [1.0, 0.0])     # the central difference needs no f0
    np.testing.assert_allclose(c, [0.0, 0.0])
    assert np.all(np.isfinite(step))
