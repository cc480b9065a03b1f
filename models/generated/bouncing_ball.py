"""Generated code for the hybrid model `bouncing_ball` — DO NOT EDIT BY HAND.

Source: models/bouncing_ball.py (sqp_robust.models.bouncing_ball).
Regenerate with: sqp-robust codegen bouncing_ball

Every function takes y = (x, u, p, t[, λ]) on the last axis, with any leading batch
axes, and returns the value, Jacobian (_jac) or second derivatives (_hess).
The _point functions (one point, written into out) are compiled by
sqp_robust.kernels with numba, NumPy floating-point error model (x/0 = inf).
"""

import numpy

ARGUMENTS = ['x', 'xdot', 'F', 'force_scale', 'restitution', 'surface_height', 't']

META = {'contact_points': {},
 'description': 'Ball under a constant force bouncing on an uncertain surface (paper §IV-A)',
 'inputs': ['F'],
 'modes': [{'constraints': ['height'],
            'contacts': [],
            'forces': [],
            'kind': 'explicit',
            'name': 'falling'},
           {'constraints': ['height'],
            'contacts': [],
            'forces': [],
            'kind': 'explicit',
            'name': 'rising'}],
 'n_q': 0,
 'name': 'bouncing_ball',
 'nominal_parameters': [1.0, 1.0, 0.0],
 'parameters': ['force_scale', 'restitution', 'surface_height'],
 'states': ['x', 'xdot'],
 'transitions': [{'reset': 'explicit', 'source': 'falling', 'target': 'rising'}],
 'units': {'F': 'N', 'height': 'm', 'surface_height': 'm', 'x': 'm', 'xdot': 'm/s'}}


def falling_f(y):
    """dynamics f of mode falling: shape (..., 2)."""
    y = numpy.asarray(y, dtype=float)
    xdot = y[..., 1]
    F = y[..., 2]
    force_scale = y[..., 3]
    out = numpy.zeros(y.shape[:-1] + (2,))
    out[..., 0] = xdot
    out[..., 1] = -F*force_scale
    return out


def falling_f_jac(y):
    """Jacobian of dynamics f of mode falling in the arguments: (..., 2, 7)."""
    y = numpy.asarray(y, dtype=float)
    F = y[..., 2]
    force_scale = y[..., 3]
    out = numpy.zeros(y.shape[:-1] + (2, 7))
    out[..., 0, 1] = 1
    out[..., 1, 2] = -force_scale
    out[..., 1, 3] = -F
    return out


def falling_f_hess(y):
    """Second derivatives of dynamics f of mode falling: (..., 2, 7, 7)."""
    y = numpy.asarray(y, dtype=float)
    out = numpy.zeros(y.shape[:-1] + (2, 7, 7))
    out[..., 1, 2, 3] = out[..., 1, 3, 2] = -1
    return out


def falling_f_point(y, out):
    """dynamics f of mode falling at one point y, into out (2,)."""
    xdot = y[1]
    F = y[2]
    force_scale = y[3]
    out[0] = xdot
    out[1] = -F*force_scale


falling_f_jac_directions = (1, 2, 3)
falling_f_hess_pairs = (17, 23)


def falling_f_hess_compact(y):
    """Second derivatives of dynamics f of mode falling on falling_f_hess_pairs: (..., 2, 2)."""
    y = numpy.asarray(y, dtype=float)
    out = numpy.zeros(y.shape[:-1] + (2, 2))
    out[..., 1, 0] = out[..., 1, 1] = -1
    return out


def falling_c(y):
    """constraints of mode falling: shape (..., 1)."""
    y = numpy.asarray(y, dtype=float)
    x = y[..., 0]
    surface_height = y[..., 5]
    out = numpy.zeros(y.shape[:-1] + (1,))
    out[..., 0] = -surface_height + x
    return out


def falling_c_jac(y):
    """Jacobian of constraints of mode falling in the arguments: (..., 1, 7)."""
    y = numpy.asarray(y, dtype=float)
    out = numpy.zeros(y.shape[:-1] + (1, 7))
    out[..., 0, 0] = 1
    out[..., 0, 5] = -1
    return out


def falling_c_hess(y):
    """Second derivatives of constraints of mode falling: (..., 1, 7, 7)."""
    y = numpy.asarray(y, dtype=float)
    out = numpy.zeros(y.shape[:-1] + (1, 7, 7))
    return out


def falling_c_point(y, out):
    """constraints of mode falling at one point y, into out (1,)."""
    x = y[0]
    surface_height = y[5]
    out[0] = -surface_height + x


falling_c_jac_directions = (0, 5)
falling_c_hess_pairs = ()


def falling_c_hess_compact(y):
    """Second derivatives of constraints of mode falling on falling_c_hess_pairs: (..., 1, 0)."""
    y = numpy.asarray(y, dtype=float)
    out = numpy.zeros(y.shape[:-1] + (1, 0))
    return out


# dynamics f of mode rising: identical to falling_f
rising_f = falling_f
rising_f_jac = falling_f_jac
rising_f_hess = falling_f_hess
rising_f_point = falling_f_point
rising_f_jac_directions = falling_f_jac_directions
rising_f_hess_pairs = falling_f_hess_pairs
rising_f_hess_compact = falling_f_hess_compact


# constraints of mode rising: identical to falling_c
rising_c = falling_c
rising_c_jac = falling_c_jac
rising_c_hess = falling_c_hess
rising_c_point = falling_c_point
rising_c_jac_directions = falling_c_jac_directions
rising_c_hess_pairs = falling_c_hess_pairs
rising_c_hess_compact = falling_c_hess_compact


# guard of falling->rising: identical to falling_c
falling_to_rising_guard = falling_c
falling_to_rising_guard_jac = falling_c_jac
falling_to_rising_guard_hess = falling_c_hess
falling_to_rising_guard_point = falling_c_point
falling_to_rising_guard_jac_directions = falling_c_jac_directions
falling_to_rising_guard_hess_pairs = falling_c_hess_pairs
falling_to_rising_guard_hess_compact = falling_c_hess_compact


def falling_to_rising_reset(y):
    """reset map of falling->rising: shape (..., 2)."""
    y = numpy.asarray(y, dtype=float)
    x = y[..., 0]
    xdot = y[..., 1]
    restitution = y[..., 4]
    out = numpy.zeros(y.shape[:-1] + (2,))
    out[..., 0] = x
    out[..., 1] = -restitution*xdot
    return out


def falling_to_rising_reset_jac(y):
    """Jacobian of reset map of falling->rising in the arguments: (..., 2, 7)."""
    y = numpy.asarray(y, dtype=float)
    xdot = y[..., 1]
    restitution = y[..., 4]
    out = numpy.zeros(y.shape[:-1] + (2, 7))
    out[..., 0, 0] = 1
    out[..., 1, 1] = -restitution
    out[..., 1, 4] = -xdot
    return out


def falling_to_rising_reset_hess(y):
    """Second derivatives of reset map of falling->rising: (..., 2, 7, 7)."""
    y = numpy.asarray(y, dtype=float)
    out = numpy.zeros(y.shape[:-1] + (2, 7, 7))
    out[..., 1, 1, 4] = out[..., 1, 4, 1] = -1
    return out


def falling_to_rising_reset_point(y, out):
    """reset map of falling->rising at one point y, into out (2,)."""
    x = y[0]
    xdot = y[1]
    restitution = y[4]
    out[0] = x
    out[1] = -restitution*xdot


falling_to_rising_reset_jac_directions = (0, 1, 4)
falling_to_rising_reset_hess_pairs = (11, 29)


def falling_to_rising_reset_hess_compact(y):
    """Second derivatives of reset map of falling->rising on falling_to_rising_reset_hess_pairs: (..., 2, 2)."""
    y = numpy.asarray(y, dtype=float)
    out = numpy.zeros(y.shape[:-1] + (2, 2))
    out[..., 1, 0] = out[..., 1, 1] = -1
    return out
