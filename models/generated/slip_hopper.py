"""Generated code for the hybrid model `slip_hopper` — DO NOT EDIT BY HAND.

Source: models/slip_hopper.py (sqp_robust.models.slip_hopper).
Regenerate with: sqp-robust codegen slip_hopper

Every function takes y = (x, u, p, t[, λ]) on the last axis, with any leading batch
axes, and returns the value, Jacobian (_jac) or second derivatives (_hess).
The _point functions (one point, written into out) are compiled by
sqp_robust.kernels with numba, NumPy floating-point error model (x/0 = inf).
"""

import numpy

ARGUMENTS = ['z', 'zdot', 'u', 'm', 'k', 't']

META = {'contact_points': {},
 'description': 'Vertical spring-loaded inverted pendulum hopper, flight→stance (paper §V-A)',
 'inputs': ['u'],
 'modes': [{'constraints': ['foot_height'],
            'contacts': [],
            'forces': [],
            'kind': 'explicit',
            'name': 'flight'},
           {'constraints': ['z', 'F_z'],
            'contacts': [],
            'forces': [],
            'kind': 'explicit',
            'name': 'stance'}],
 'n_q': 0,
 'name': 'slip_hopper',
 'nominal_parameters': [1.0, 100.0],
 'parameters': ['m', 'k'],
 'states': ['z', 'zdot'],
 'transitions': [{'reset': 'identity', 'source': 'flight', 'target': 'stance'}],
 'units': {'F_z': 'N',
           'foot_height': 'm',
           'k': 'N/m',
           'm': 'kg',
           'u': 'N',
           'z': 'm',
           'zdot': 'm/s'}}


def flight_f(y):
    """dynamics f of mode flight: shape (..., 2)."""
    y = numpy.asarray(y, dtype=float)
    zdot = y[..., 1]
    out = numpy.zeros(y.shape[:-1] + (2,))
    out[..., 0] = zdot
    out[..., 1] = -9.81
    return out


def flight_f_jac(y):
    """Jacobian of dynamics f of mode flight in the arguments: (..., 2, 6)."""
    y = numpy.asarray(y, dtype=float)
    out = numpy.zeros(y.shape[:-1] + (2, 6))
    out[..., 0, 1] = 1
    return out


def flight_f_hess(y):
    """Second derivatives of dynamics f of mode flight: (..., 2, 6, 6)."""
    y = numpy.asarray(y, dtype=float)
    out = numpy.zeros(y.shape[:-1] + (2, 6, 6))
    return out


def flight_f_point(y, out):
    """dynamics f of mode flight at one point y, into out (2,)."""
    zdot = y[1]
    out[0] = zdot
    out[1] = -9.81


flight_f_jac_directions = (1,)
flight_f_hess_pairs = ()


def flight_f_hess_compact(y):
    """Second derivatives of dynamics f of mode flight on flight_f_hess_pairs: (..., 2, 0)."""
    y = numpy.asarray(y, dtype=float)
    out = numpy.zeros(y.shape[:-1] + (2, 0))
    return out


def flight_c(y):
    """constraints of mode flight: shape (..., 1)."""
    y = numpy.asarray(y, dtype=float)
    z = y[..., 0]
    u = y[..., 2]
    k = y[..., 4]
    out = numpy.zeros(y.shape[:-1] + (1,))
    out[..., 0] = z - 0.25 - u/k
    return out


def flight_c_jac(y):
    """Jacobian of constraints of mode flight in the arguments: (..., 1, 6)."""
    y = numpy.asarray(y, dtype=float)
    u = y[..., 2]
    k = y[..., 4]
    out = numpy.zeros(y.shape[:-1] + (1, 6))
    out[..., 0, 0] = 1
    out[..., 0, 2] = -1/k
    out[..., 0, 4] = u/k**2
    return out


def flight_c_hess(y):
    """Second derivatives of constraints of mode flight: (..., 1, 6, 6)."""
    y = numpy.asarray(y, dtype=float)
    u = y[..., 2]
    k = y[..., 4]
    out = numpy.zeros(y.shape[:-1] + (1, 6, 6))
    out[..., 0, 2, 4] = out[..., 0, 4, 2] = k**(-2.0)
    out[..., 0, 4, 4] = -2*u/k**3
    return out


def flight_c_point(y, out):
    """constraints of mode flight at one point y, into out (1,)."""
    z = y[0]
    u = y[2]
    k = y[4]
    out[0] = z - 0.25 - u/k


flight_c_jac_directions = (0, 2, 4)
flight_c_hess_pairs = (16, 26, 28)


def flight_c_hess_compact(y):
    """Second derivatives of constraints of mode flight on flight_c_hess_pairs: (..., 1, 3)."""
    y = numpy.asarray(y, dtype=float)
    u = y[..., 2]
    k = y[..., 4]
    out = numpy.zeros(y.shape[:-1] + (1, 3))
    out[..., 0, 0] = out[..., 0, 1] = k**(-2.0)
    out[..., 0, 2] = -2*u/k**3
    return out


def stance_f(y):
    """dynamics f of mode stance: shape (..., 2)."""
    y = numpy.asarray(y, dtype=float)
    z = y[..., 0]
    zdot = y[..., 1]
    u = y[..., 2]
    m = y[..., 3]
    k = y[..., 4]
    out = numpy.zeros(y.shape[:-1] + (2,))
    out[..., 0] = zdot
    out[..., 1] = -9.81 + (k*(0.25 - z) + u)/m
    return out


def stance_f_jac(y):
    """Jacobian of dynamics f of mode stance in the arguments: (..., 2, 6)."""
    y = numpy.asarray(y, dtype=float)
    z = y[..., 0]
    u = y[..., 2]
    m = y[..., 3]
    k = y[..., 4]
    _c0 = m**(-1.0)
    _c1 = 0.25 - z
    out = numpy.zeros(y.shape[:-1] + (2, 6))
    out[..., 0, 1] = 1
    out[..., 1, 0] = -_c0*k
    out[..., 1, 2] = _c0
    out[..., 1, 3] = -(_c1*k + u)/m**2
    out[..., 1, 4] = _c0*_c1
    return out


def stance_f_hess(y):
    """Second derivatives of dynamics f of mode stance: (..., 2, 6, 6)."""
    y = numpy.asarray(y, dtype=float)
    z = y[..., 0]
    u = y[..., 2]
    m = y[..., 3]
    k = y[..., 4]
    _c0 = m**(-2.0)
    _c1 = 0.25 - z
    out = numpy.zeros(y.shape[:-1] + (2, 6, 6))
    out[..., 1, 0, 3] = out[..., 1, 3, 0] = _c0*k
    out[..., 1, 0, 4] = out[..., 1, 4, 0] = -1/m
    out[..., 1, 2, 3] = out[..., 1, 3, 2] = -_c0
    out[..., 1, 3, 3] = 2*(_c1*k + u)/m**3
    out[..., 1, 3, 4] = out[..., 1, 4, 3] = -_c0*_c1
    return out


def stance_f_point(y, out):
    """dynamics f of mode stance at one point y, into out (2,)."""
    z = y[0]
    zdot = y[1]
    u = y[2]
    m = y[3]
    k = y[4]
    out[0] = zdot
    out[1] = -9.81 + (k*(0.25 - z) + u)/m


stance_f_jac_directions = (0, 1, 2, 3, 4)
stance_f_hess_pairs = (3, 4, 15, 18, 20, 21, 22, 24, 27)


def stance_f_hess_compact(y):
    """Second derivatives of dynamics f of mode stance on stance_f_hess_pairs: (..., 2, 9)."""
    y = numpy.asarray(y, dtype=float)
    z = y[..., 0]
    u = y[..., 2]
    m = y[..., 3]
    k = y[..., 4]
    _c0 = m**(-2.0)
    _c1 = 0.25 - z
    out = numpy.zeros(y.shape[:-1] + (2, 9))
    out[..., 1, 0] = out[..., 1, 3] = _c0*k
    out[..., 1, 1] = out[..., 1, 7] = -1/m
    out[..., 1, 2] = out[..., 1, 4] = -_c0
    out[..., 1, 5] = 2*(_c1*k + u)/m**3
    out[..., 1, 6] = out[..., 1, 8] = -_c0*_c1
    return out


def stance_c(y):
    """constraints of mode stance: shape (..., 2)."""
    y = numpy.asarray(y, dtype=float)
    z = y[..., 0]
    u = y[..., 2]
    k = y[..., 4]
    out = numpy.zeros(y.shape[:-1] + (2,))
    out[..., 0] = z
    out[..., 1] = k*(0.25 - z) + u
    return out


def stance_c_jac(y):
    """Jacobian of constraints of mode stance in the arguments: (..., 2, 6)."""
    y = numpy.asarray(y, dtype=float)
    z = y[..., 0]
    k = y[..., 4]
    out = numpy.zeros(y.shape[:-1] + (2, 6))
    out[..., 0, 0] = 1
    out[..., 1, 0] = -k
    out[..., 1, 2] = 1
    out[..., 1, 4] = 0.25 - z
    return out


def stance_c_hess(y):
    """Second derivatives of constraints of mode stance: (..., 2, 6, 6)."""
    y = numpy.asarray(y, dtype=float)
    out = numpy.zeros(y.shape[:-1] + (2, 6, 6))
    out[..., 1, 0, 4] = out[..., 1, 4, 0] = -1
    return out


def stance_c_point(y, out):
    """constraints of mode stance at one point y, into out (2,)."""
    z = y[0]
    u = y[2]
    k = y[4]
    out[0] = z
    out[1] = k*(0.25 - z) + u


stance_c_jac_directions = (0, 2, 4)
stance_c_hess_pairs = (4, 24)


def stance_c_hess_compact(y):
    """Second derivatives of constraints of mode stance on stance_c_hess_pairs: (..., 2, 2)."""
    y = numpy.asarray(y, dtype=float)
    out = numpy.zeros(y.shape[:-1] + (2, 2))
    out[..., 1, 0] = out[..., 1, 1] = -1
    return out


# guard of flight->stance: identical to flight_c
flight_to_stance_guard = flight_c
flight_to_stance_guard_jac = flight_c_jac
flight_to_stance_guard_hess = flight_c_hess
flight_to_stance_guard_point = flight_c_point
flight_to_stance_guard_jac_directions = flight_c_jac_directions
flight_to_stance_guard_hess_pairs = flight_c_hess_pairs
flight_to_stance_guard_hess_compact = flight_c_hess_compact
