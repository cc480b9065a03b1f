"""Generated code for the hybrid model `planar_quadruped` — DO NOT EDIT BY HAND.

Source: models/planar_quadruped.py (sqp_robust.models.planar_quadruped).
Regenerate with: sqp-robust codegen planar_quadruped

Every function takes y = (x, u, p, t[, λ]) on the last axis, with any leading batch
axes, and returns the value, Jacobian (_jac) or second derivatives (_hess).
The _point functions (one point, written into out) are compiled by
sqp_robust.kernels with numba, NumPy floating-point error model (x/0 = inf).
"""

import numpy

ARGUMENTS = ['x', 'z', 'theta', 'alpha_f', 'beta_f', 'alpha_r', 'beta_r', 'xdot', 'zdot', 'thetadot', 'alpha_fdot', 'beta_fdot', 'alpha_rdot', 'beta_rdot', 'tau_alpha_f', 'tau_beta_f', 'tau_alpha_r', 'tau_beta_r', 'm', 'I', 'k', 'b', 't']

META = {'contact_points': {'front': 2, 'rear': 2},
 'description': 'Planar quadruped with parallel-elastic joints landing, flight→front→double '
                'stance (paper §V-B)',
 'inputs': ['tau_alpha_f', 'tau_beta_f', 'tau_alpha_r', 'tau_beta_r'],
 'modes': [{'constraints': ['front_height', 'rear_height'],
            'contacts': [],
            'forces': [],
            'kind': 'lagrangian',
            'name': 'flight'},
           {'constraints': ['front_Fz', 'front_slip_pos', 'front_slip_neg', 'rear_height'],
            'contacts': ['front'],
            'forces': ['front_Fx', 'front_Fz'],
            'kind': 'lagrangian',
            'name': 'front_stance'},
           {'constraints': ['front_Fz',
                            'front_slip_pos',
                            'front_slip_neg',
                            'rear_Fz',
                            'rear_slip_pos',
                            'rear_slip_neg'],
            'contacts': ['front', 'rear'],
            'forces': ['front_Fx', 'front_Fz', 'rear_Fx', 'rear_Fz'],
            'kind': 'lagrangian',
            'name': 'double_stance'}],
 'n_q': 7,
 'name': 'planar_quadruped',
 'nominal_parameters': [5.0, 0.1, 15.0, 0.2],
 'parameters': ['m', 'I', 'k', 'b'],
 'states': ['x',
            'z',
            'theta',
            'alpha_f',
            'beta_f',
            'alpha_r',
            'beta_r',
            'xdot',
            'zdot',
            'thetadot',
            'alpha_fdot',
            'beta_fdot',
            'alpha_rdot',
            'beta_rdot'],
 'transitions': [{'constraints': ['front_impulse_z',
                                  'front_impact_slip_pos',
                                  'front_impact_slip_neg'],
                  'impulses': ['front_Lx', 'front_Lz'],
                  'reset': 'plastic',
                  'source': 'flight',
                  'target': 'front_stance'},
                 {'constraints': ['front_impulse_z',
                                  'front_impact_slip_pos',
                                  'front_impact_slip_neg',
                                  'rear_impulse_z',
                                  'rear_impact_slip_pos',
                                  'rear_impact_slip_neg'],
                  'impulses': ['front_Lx', 'front_Lz', 'rear_Lx', 'rear_Lz'],
                  'reset': 'plastic',
                  'source': 'front_stance',
                  'target': 'double_stance'}],
 'units': {'I': 'kg m²',
           'alpha_f': 'rad',
           'alpha_fdot': 'rad/s',
           'alpha_r': 'rad',
           'alpha_rdot': 'rad/s',
           'b': 'N m s/rad',
           'beta_f': 'rad',
           'beta_fdot': 'rad/s',
           'beta_r': 'rad',
           'beta_rdot': 'rad/s',
           'front_Fz': 'N',
           'front_height': 'm',
           'front_impact_slip_neg': 'N s',
           'front_impact_slip_pos': 'N s',
           'front_impulse_z': 'N s',
           'front_slip_neg': 'N',
           'front_slip_pos': 'N',
           'k': 'N m/rad',
           'm': 'kg',
           'rear_Fz': 'N',
           'rear_height': 'm',
           'rear_impact_slip_neg': 'N s',
           'rear_impact_slip_pos': 'N s',
           'rear_impulse_z': 'N s',
           'rear_slip_neg': 'N',
           'rear_slip_pos': 'N',
           'tau_alpha_f': 'N m',
           'tau_alpha_r': 'N m',
           'tau_beta_f': 'N m',
           'tau_beta_r': 'N m',
           'theta': 'rad',
           'thetadot': 'rad/s',
           'x': 'm',
           'xdot': 'm/s',
           'z': 'm',
           'zdot': 'm/s'}}


def flight_M(y):
    """mass matrix of mode flight (row-major): shape (..., 49)."""
    y = numpy.asarray(y, dtype=float)
    m = y[..., 18]
    I = y[..., 19]
    out = numpy.zeros(y.shape[:-1] + (49,))
    out[..., 0] = m
    out[..., 8] = m
    out[..., 16] = I + 0.02
    out[..., 17] = 0.005
    out[..., 18] = 0.005
    out[..., 19] = 0.005
    out[..., 20] = 0.005
    out[..., 23] = 0.005
    out[..., 24] = 0.005
    out[..., 30] = 0.005
    out[..., 32] = 0.005
    out[..., 37] = 0.005
    out[..., 40] = 0.005
    out[..., 44] = 0.005
    out[..., 48] = 0.005
    return out


def flight_M_jac(y):
    """Jacobian of mass matrix of mode flight (row-major) in the arguments: (..., 49, 23)."""
    y = numpy.asarray(y, dtype=float)
    out = numpy.zeros(y.shape[:-1] + (49, 23))
    out[..., 0, 18] = 1
    out[..., 8, 18] = 1
    out[..., 16, 19] = 1
    return out


def flight_M_hess(y):
    """Second derivatives of mass matrix of mode flight (row-major): (..., 49, 23, 23)."""
    y = numpy.asarray(y, dtype=float)
    out = numpy.zeros(y.shape[:-1] + (49, 23, 23))
    return out


def flight_M_point(y, out):
    """mass matrix of mode flight (row-major) at one point y, into out (49,)."""
    m = y[18]
    I = y[19]
    out[0] = m
    out[1] = 0
    out[2] = 0
    out[3] = 0
    out[4] = 0
    out[5] = 0
    out[6] = 0
    out[7] = 0
    out[8] = m
    out[9] = 0
    out[10] = 0
    out[11] = 0
    out[12] = 0
    out[13] = 0
    out[14] = 0
    out[15] = 0
    out[16] = I + 0.02
    out[17] = 0.005
    out[18] = 0.005
    out[19] = 0.005
    out[20] = 0.005
    out[21] = 0
    out[22] = 0
    out[23] = 0.005
    out[24] = 0.005
    out[25] = 0
    out[26] = 0
    out[27] = 0
    out[28] = 0
    out[29] = 0
    out[30] = 0.005
    out[31] = 0
    out[32] = 0.005
    out[33] = 0
    out[34] = 0
    out[35] = 0
    out[36] = 0
    out[37] = 0.005
    out[38] = 0
    out[39] = 0
    out[40] = 0.005
    out[41] = 0
    out[42] = 0
    out[43] = 0
    out[44] = 0.005
    out[45] = 0
    out[46] = 0
    out[47] = 0
    out[48] = 0.005


flight_M_jac_directions = (18, 19)
flight_M_hess_pairs = ()


def flight_M_hess_compact(y):
    """Second derivatives of mass matrix of mode flight (row-major) on flight_M_hess_pairs: (..., 49, 0)."""
    y = numpy.asarray(y, dtype=float)
    out = numpy.zeros(y.shape[:-1] + (49, 0))
    return out


def flight_Q(y):
    """generalised forces of mode flight: shape (..., 7)."""
    y = numpy.asarray(y, dtype=float)
    alpha_f = y[..., 3]
    beta_f = y[..., 4]
    alpha_r = y[..., 5]
    beta_r = y[..., 6]
    alpha_fdot = y[..., 10]
    beta_fdot = y[..., 11]
    alpha_rdot = y[..., 12]
    beta_rdot = y[..., 13]
    tau_alpha_f = y[..., 14]
    tau_beta_f = y[..., 15]
    tau_alpha_r = y[..., 16]
    tau_beta_r = y[..., 17]
    m = y[..., 18]
    k = y[..., 20]
    b = y[..., 21]
    out = numpy.zeros(y.shape[:-1] + (7,))
    out[..., 1] = -9.81*m
    out[..., 3] = -alpha_fdot*b - k*(alpha_f + 2.356194490192345) + tau_alpha_f
    out[..., 4] = -b*beta_fdot - k*(beta_f + 0.7853981633974483) + tau_beta_f
    out[..., 5] = -alpha_rdot*b - k*(alpha_r + 2.356194490192345) + tau_alpha_r
    out[..., 6] = -b*beta_rdot - k*(beta_r + 0.7853981633974483) + tau_beta_r
    return out


def flight_Q_jac(y):
    """Jacobian of generalised forces of mode flight in the arguments: (..., 7, 23)."""
    y = numpy.asarray(y, dtype=float)
    alpha_f = y[..., 3]
    beta_f = y[..., 4]
    alpha_r = y[..., 5]
    beta_r = y[..., 6]
    alpha_fdot = y[..., 10]
    beta_fdot = y[..., 11]
    alpha_rdot = y[..., 12]
    beta_rdot = y[..., 13]
    k = y[..., 20]
    b = y[..., 21]
    _c0 = -k
    _c1 = -b
    out = numpy.zeros(y.shape[:-1] + (7, 23))
    out[..., 1, 18] = -9.81
    out[..., 3, 3] = _c0
    out[..., 3, 10] = _c1
    out[..., 3, 14] = 1
    out[..., 3, 20] = -alpha_f - 2.356194490192345
    out[..., 3, 21] = -alpha_fdot
    out[..., 4, 4] = _c0
    out[..., 4, 11] = _c1
    out[..., 4, 15] = 1
    out[..., 4, 20] = -beta_f - 0.7853981633974483
    out[..., 4, 21] = -beta_fdot
    out[..., 5, 5] = _c0
    out[..., 5, 12] = _c1
    out[..., 5, 16] = 1
    out[..., 5, 20] = -alpha_r - 2.356194490192345
    out[..., 5, 21] = -alpha_rdot
    out[..., 6, 6] = _c0
    out[..., 6, 13] = _c1
    out[..., 6, 17] = 1
    out[..., 6, 20] = -beta_r - 0.7853981633974483
    out[..., 6, 21] = -beta_rdot
    return out


def flight_Q_hess(y):
    """Second derivatives of generalised forces of mode flight: (..., 7, 23, 23)."""
    y = numpy.asarray(y, dtype=float)
    out = numpy.zeros(y.shape[:-1] + (7, 23, 23))
    out[..., 3, 3, 20] = out[..., 3, 20, 3] = -1
    out[..., 3, 10, 21] = out[..., 3, 21, 10] = -1
    out[..., 4, 4, 20] = out[..., 4, 20, 4] = -1
    out[..., 4, 11, 21] = out[..., 4, 21, 11] = -1
    out[..., 5, 5, 20] = out[..., 5, 20, 5] = -1
    out[..., 5, 12, 21] = out[..., 5, 21, 12] = -1
    out[..., 6, 6, 20] = out[..., 6, 20, 6] = -1
    out[..., 6, 13, 21] = out[..., 6, 21, 13] = -1
    return out


def flight_Q_point(y, out):
    """generalised forces of mode flight at one point y, into out (7,)."""
    alpha_f = y[3]
    beta_f = y[4]
    alpha_r = y[5]
    beta_r = y[6]
    alpha_fdot = y[10]
    beta_fdot = y[11]
    alpha_rdot = y[12]
    beta_rdot = y[13]
    tau_alpha_f = y[14]
    tau_beta_f = y[15]
    tau_alpha_r = y[16]
    tau_beta_r = y[17]
    m = y[18]
    k = y[20]
    b = y[21]
    out[0] = 0
    out[1] = -9.81*m
    out[2] = 0
    out[3] = -alpha_fdot*b - k*(alpha_f + 2.356194490192345) + tau_alpha_f
    out[4] = -b*beta_fdot - k*(beta_f + 0.7853981633974483) + tau_beta_f
    out[5] = -alpha_rdot*b - k*(alpha_r + 2.356194490192345) + tau_alpha_r
    out[6] = -b*beta_rdot - k*(beta_r + 0.7853981633974483) + tau_beta_r


flight_Q_jac_directions = (3, 4, 5, 6, 10, 11, 12, 13, 14, 15, 16, 17, 18, 20, 21)
flight_Q_hess_pairs = (89, 112, 135, 158, 251, 274, 297, 320, 463, 464, 465, 466, 493, 494, 495, 496)


def flight_Q_hess_compact(y):
    """Second derivatives of generalised forces of mode flight on flight_Q_hess_pairs: (..., 7, 16)."""
    y = numpy.asarray(y, dtype=float)
    out = numpy.zeros(y.shape[:-1] + (7, 16))
    out[..., 3, 0] = out[..., 3, 8] = -1
    out[..., 3, 4] = out[..., 3, 12] = -1
    out[..., 4, 1] = out[..., 4, 9] = -1
    out[..., 4, 5] = out[..., 4, 13] = -1
    out[..., 5, 2] = out[..., 5, 10] = -1
    out[..., 5, 6] = out[..., 5, 14] = -1
    out[..., 6, 3] = out[..., 6, 11] = -1
    out[..., 6, 7] = out[..., 6, 15] = -1
    return out


def flight_c(y):
    """constraints of mode flight: shape (..., 2)."""
    y = numpy.asarray(y, dtype=float)
    z = y[..., 1]
    theta = y[..., 2]
    alpha_f = y[..., 3]
    beta_f = y[..., 4]
    alpha_r = y[..., 5]
    beta_r = y[..., 6]
    _c0 = 0.2*numpy.sin(theta)
    out = numpy.zeros(y.shape[:-1] + (2,))
    out[..., 0] = _c0 + z + 0.15*numpy.sin(alpha_f + theta) + 0.15*numpy.sin(beta_f + theta)
    out[..., 1] = -_c0 + z + 0.15*numpy.sin(alpha_r + theta) + 0.15*numpy.sin(beta_r + theta)
    return out


def flight_c_jac(y):
    """Jacobian of constraints of mode flight in the arguments: (..., 2, 23)."""
    y = numpy.asarray(y, dtype=float)
    theta = y[..., 2]
    alpha_f = y[..., 3]
    beta_f = y[..., 4]
    alpha_r = y[..., 5]
    beta_r = y[..., 6]
    _c0 = 0.2*numpy.cos(theta)
    _c1 = 0.15*numpy.cos(alpha_f + theta)
    _c2 = 0.15*numpy.cos(beta_f + theta)
    _c3 = 0.15*numpy.cos(alpha_r + theta)
    _c4 = 0.15*numpy.cos(beta_r + theta)
    out = numpy.zeros(y.shape[:-1] + (2, 23))
    out[..., 0, 1] = 1
    out[..., 0, 2] = _c0 + _c1 + _c2
    out[..., 0, 3] = _c1
    out[..., 0, 4] = _c2
    out[..., 1, 1] = 1
    out[..., 1, 2] = -_c0 + _c3 + _c4
    out[..., 1, 5] = _c3
    out[..., 1, 6] = _c4
    return out


def flight_c_hess(y):
    """Second derivatives of constraints of mode flight: (..., 2, 23, 23)."""
    y = numpy.asarray(y, dtype=float)
    theta = y[..., 2]
    alpha_f = y[..., 3]
    beta_f = y[..., 4]
    alpha_r = y[..., 5]
    beta_r = y[..., 6]
    _c0 = 0.2*numpy.sin(theta)
    _c1 = 0.15*numpy.sin(alpha_f + theta)
    _c2 = 0.15*numpy.sin(beta_f + theta)
    _c3 = -_c1
    _c4 = -_c2
    _c5 = 0.15*numpy.sin(alpha_r + theta)
    _c6 = 0.15*numpy.sin(beta_r + theta)
    _c7 = -_c5
    _c8 = -_c6
    out = numpy.zeros(y.shape[:-1] + (2, 23, 23))
    out[..., 0, 2, 2] = -_c0 - _c1 - _c2
    out[..., 0, 2, 3] = out[..., 0, 3, 2] = _c3
    out[..., 0, 2, 4] = out[..., 0, 4, 2] = _c4
    out[..., 0, 3, 3] = _c3
    out[..., 0, 4, 4] = _c4
    out[..., 1, 2, 2] = _c0 - _c5 - _c6
    out[..., 1, 2, 5] = out[..., 1, 5, 2] = _c7
    out[..., 1, 2, 6] = out[..., 1, 6, 2] = _c8
    out[..., 1, 5, 5] = _c7
    out[..., 1, 6, 6] = _c8
    return out


def flight_c_point(y, out):
    """constraints of mode flight at one point y, into out (2,)."""
    z = y[1]
    theta = y[2]
    alpha_f = y[3]
    beta_f = y[4]
    alpha_r = y[5]
    beta_r = y[6]
    _c0 = 0.2*numpy.sin(theta)
    out[0] = _c0 + z + 0.15*numpy.sin(alpha_f + theta) + 0.15*numpy.sin(beta_f + theta)
    out[1] = -_c0 + z + 0.15*numpy.sin(alpha_r + theta) + 0.15*numpy.sin(beta_r + theta)


flight_c_jac_directions = (1, 2, 3, 4, 5, 6)
flight_c_hess_pairs = (48, 49, 50, 51, 52, 71, 72, 94, 96, 117, 120, 140, 144)


def flight_c_hess_compact(y):
    """Second derivatives of constraints of mode flight on flight_c_hess_pairs: (..., 2, 13)."""
    y = numpy.asarray(y, dtype=float)
    theta = y[..., 2]
    alpha_f = y[..., 3]
    beta_f = y[..., 4]
    alpha_r = y[..., 5]
    beta_r = y[..., 6]
    _c0 = 0.2*numpy.sin(theta)
    _c1 = 0.15*numpy.sin(alpha_f + theta)
    _c2 = 0.15*numpy.sin(beta_f + theta)
    _c3 = -_c1
    _c4 = -_c2
    _c5 = 0.15*numpy.sin(alpha_r + theta)
    _c6 = 0.15*numpy.sin(beta_r + theta)
    _c7 = -_c5
    _c8 = -_c6
    out = numpy.zeros(y.shape[:-1] + (2, 13))
    out[..., 0, 0] = -_c0 - _c1 - _c2
    out[..., 0, 1] = out[..., 0, 5] = _c3
    out[..., 0, 2] = out[..., 0, 7] = _c4
    out[..., 0, 6] = _c3
    out[..., 0, 8] = _c4
    out[..., 1, 0] = _c0 - _c5 - _c6
    out[..., 1, 3] = out[..., 1, 9] = _c7
    out[..., 1, 4] = out[..., 1, 11] = _c8
    out[..., 1, 10] = _c7
    out[..., 1, 12] = _c8
    return out


# mass matrix of mode front_stance (row-major): identical to flight_M
front_stance_M = flight_M
front_stance_M_jac = flight_M_jac
front_stance_M_hess = flight_M_hess
front_stance_M_point = flight_M_point
front_stance_M_jac_directions = flight_M_jac_directions
front_stance_M_hess_pairs = flight_M_hess_pairs
front_stance_M_hess_compact = flight_M_hess_compact


# generalised forces of mode front_stance: identical to flight_Q
front_stance_Q = flight_Q
front_stance_Q_jac = flight_Q_jac
front_stance_Q_hess = flight_Q_hess
front_stance_Q_point = flight_Q_point
front_stance_Q_jac_directions = flight_Q_jac_directions
front_stance_Q_hess_pairs = flight_Q_hess_pairs
front_stance_Q_hess_compact = flight_Q_hess_compact


def front_stance_J(y):
    """contact Jacobian of mode front_stance (row-major): shape (..., 14)."""
    y = numpy.asarray(y, dtype=float)
    theta = y[..., 2]
    alpha_f = y[..., 3]
    beta_f = y[..., 4]
    _c0 = alpha_f + theta
    _c1 = 0.15*numpy.sin(_c0)
    _c2 = beta_f + theta
    _c3 = 0.15*numpy.sin(_c2)
    _c4 = 0.15*numpy.cos(_c0)
    _c5 = 0.15*numpy.cos(_c2)
    out = numpy.zeros(y.shape[:-1] + (14,))
    out[..., 0] = 1
    out[..., 2] = -_c1 - _c3 - 0.2*numpy.sin(theta)
    out[..., 3] = -_c1
    out[..., 4] = -_c3
    out[..., 8] = 1
    out[..., 9] = _c4 + _c5 + 0.2*numpy.cos(theta)
    out[..., 10] = _c4
    out[..., 11] = _c5
    return out


def front_stance_J_jac(y):
    """Jacobian of contact Jacobian of mode front_stance (row-major) in the arguments: (..., 14, 23)."""
    y = numpy.asarray(y, dtype=float)
    theta = y[..., 2]
    alpha_f = y[..., 3]
    beta_f = y[..., 4]
    _c0 = alpha_f + theta
    _c1 = 0.15*numpy.cos(_c0)
    _c2 = beta_f + theta
    _c3 = 0.15*numpy.cos(_c2)
    _c4 = -_c1
    _c5 = -_c3
    _c6 = 0.15*numpy.sin(_c0)
    _c7 = 0.15*numpy.sin(_c2)
    _c8 = -_c6
    _c9 = -_c7
    out = numpy.zeros(y.shape[:-1] + (14, 23))
    out[..., 2, 2] = -_c1 - _c3 - 0.2*numpy.cos(theta)
    out[..., 2, 3] = _c4
    out[..., 2, 4] = _c5
    out[..., 3, 2] = _c4
    out[..., 3, 3] = _c4
    out[..., 4, 2] = _c5
    out[..., 4, 4] = _c5
    out[..., 9, 2] = -_c6 - _c7 - 0.2*numpy.sin(theta)
    out[..., 9, 3] = _c8
    out[..., 9, 4] = _c9
    out[..., 10, 2] = _c8
    out[..., 10, 3] = _c8
    out[..., 11, 2] = _c9
    out[..., 11, 4] = _c9
    return out


def front_stance_J_hess(y):
    """Second derivatives of contact Jacobian of mode front_stance (row-major): (..., 14, 23, 23)."""
    y = numpy.asarray(y, dtype=float)
    theta = y[..., 2]
    alpha_f = y[..., 3]
    beta_f = y[..., 4]
    _c0 = alpha_f + theta
    _c1 = 0.15*numpy.sin(_c0)
    _c2 = beta_f + theta
    _c3 = 0.15*numpy.sin(_c2)
    _c4 = 0.15*numpy.cos(_c0)
    _c5 = 0.15*numpy.cos(_c2)
    _c6 = -_c4
    _c7 = -_c5
    out = numpy.zeros(y.shape[:-1] + (14, 23, 23))
    out[..., 2, 2, 2] = _c1 + _c3 + 0.2*numpy.sin(theta)
    out[..., 2, 2, 3] = out[..., 2, 3, 2] = _c1
    out[..., 2, 2, 4] = out[..., 2, 4, 2] = _c3
    out[..., 2, 3, 3] = _c1
    out[..., 2, 4, 4] = _c3
    out[..., 3, 2, 2] = _c1
    out[..., 3, 2, 3] = out[..., 3, 3, 2] = _c1
    out[..., 3, 3, 3] = _c1
    out[..., 4, 2, 2] = _c3
    out[..., 4, 2, 4] = out[..., 4, 4, 2] = _c3
    out[..., 4, 4, 4] = _c3
    out[..., 9, 2, 2] = -_c4 - _c5 - 0.2*numpy.cos(theta)
    out[..., 9, 2, 3] = out[..., 9, 3, 2] = _c6
    out[..., 9, 2, 4] = out[..., 9, 4, 2] = _c7
    out[..., 9, 3, 3] = _c6
    out[..., 9, 4, 4] = _c7
    out[..., 10, 2, 2] = _c6
    out[..., 10, 2, 3] = out[..., 10, 3, 2] = _c6
    out[..., 10, 3, 3] = _c6
    out[..., 11, 2, 2] = _c7
    out[..., 11, 2, 4] = out[..., 11, 4, 2] = _c7
    out[..., 11, 4, 4] = _c7
    return out


def front_stance_J_point(y, out):
    """contact Jacobian of mode front_stance (row-major) at one point y, into out (14,)."""
    theta = y[2]
    alpha_f = y[3]
    beta_f = y[4]
    _c0 = alpha_f + theta
    _c1 = 0.15*numpy.sin(_c0)
    _c2 = beta_f + theta
    _c3 = 0.15*numpy.sin(_c2)
    _c4 = 0.15*numpy.cos(_c0)
    _c5 = 0.15*numpy.cos(_c2)
    out[0] = 1
    out[1] = 0
    out[2] = -_c1 - _c3 - 0.2*numpy.sin(theta)
    out[3] = -_c1
    out[4] = -_c3
    out[5] = 0
    out[6] = 0
    out[7] = 0
    out[8] = 1
    out[9] = _c4 + _c5 + 0.2*numpy.cos(theta)
    out[10] = _c4
    out[11] = _c5
    out[12] = 0
    out[13] = 0


front_stance_J_jac_directions = (2, 3, 4)
front_stance_J_hess_pairs = (48, 49, 50, 71, 72, 94, 96)


def front_stance_J_hess_compact(y):
    """Second derivatives of contact Jacobian of mode front_stance (row-major) on front_stance_J_hess_pairs: (..., 14, 7)."""
    y = numpy.asarray(y, dtype=float)
    theta = y[..., 2]
    alpha_f = y[..., 3]
    beta_f = y[..., 4]
    _c0 = alpha_f + theta
    _c1 = 0.15*numpy.sin(_c0)
    _c2 = beta_f + theta
    _c3 = 0.15*numpy.sin(_c2)
    _c4 = 0.15*numpy.cos(_c0)
    _c5 = 0.15*numpy.cos(_c2)
    _c6 = -_c4
    _c7 = -_c5
    out = numpy.zeros(y.shape[:-1] + (14, 7))
    out[..., 2, 0] = _c1 + _c3 + 0.2*numpy.sin(theta)
    out[..., 2, 1] = out[..., 2, 3] = _c1
    out[..., 2, 2] = out[..., 2, 5] = _c3
    out[..., 2, 4] = _c1
    out[..., 2, 6] = _c3
    out[..., 3, 0] = _c1
    out[..., 3, 1] = out[..., 3, 3] = _c1
    out[..., 3, 4] = _c1
    out[..., 4, 0] = _c3
    out[..., 4, 2] = out[..., 4, 5] = _c3
    out[..., 4, 6] = _c3
    out[..., 9, 0] = -_c4 - _c5 - 0.2*numpy.cos(theta)
    out[..., 9, 1] = out[..., 9, 3] = _c6
    out[..., 9, 2] = out[..., 9, 5] = _c7
    out[..., 9, 4] = _c6
    out[..., 9, 6] = _c7
    out[..., 10, 0] = _c6
    out[..., 10, 1] = out[..., 10, 3] = _c6
    out[..., 10, 4] = _c6
    out[..., 11, 0] = _c7
    out[..., 11, 2] = out[..., 11, 5] = _c7
    out[..., 11, 6] = _c7
    return out


def front_stance_Jdqd(y):
    """contact acceleration bias J̇q̇ of mode front_stance: shape (..., 2)."""
    y = numpy.asarray(y, dtype=float)
    theta = y[..., 2]
    alpha_f = y[..., 3]
    beta_f = y[..., 4]
    thetadot = y[..., 9]
    alpha_fdot = y[..., 10]
    beta_fdot = y[..., 11]
    _c0 = alpha_f + theta
    _c1 = 0.15*numpy.cos(_c0)
    _c2 = _c1*alpha_fdot
    _c3 = beta_f + theta
    _c4 = 0.15*numpy.cos(_c3)
    _c5 = _c4*beta_fdot
    _c6 = 0.15*numpy.sin(_c0)
    _c7 = _c6*alpha_fdot
    _c8 = 0.15*numpy.sin(_c3)
    _c9 = _c8*beta_fdot
    out = numpy.zeros(y.shape[:-1] + (2,))
    out[..., 0] = alpha_fdot*(-_c1*thetadot - _c2) + beta_fdot*(-_c4*thetadot - _c5) + thetadot*(-_c2 - _c5 + thetadot*(-_c1 - _c4 - 0.2*numpy.cos(theta)))
    out[..., 1] = alpha_fdot*(-_c6*thetadot - _c7) + beta_fdot*(-_c8*thetadot - _c9) + thetadot*(-_c7 - _c9 + thetadot*(-_c6 - _c8 - 0.2*numpy.sin(theta)))
    return out


def front_stance_Jdqd_jac(y):
    """Jacobian of contact acceleration bias J̇q̇ of mode front_stance in the arguments: (..., 2, 23)."""
    y = numpy.asarray(y, dtype=float)
    theta = y[..., 2]
    alpha_f = y[..., 3]
    beta_f = y[..., 4]
    thetadot = y[..., 9]
    alpha_fdot = y[..., 10]
    beta_fdot = y[..., 11]
    _c0 = alpha_f + theta
    _c1 = numpy.sin(_c0)
    _c2 = 0.15*_c1
    _c3 = _c2*alpha_fdot
    _c4 = _c2*thetadot + _c3
    _c5 = _c4*alpha_fdot
    _c6 = beta_f + theta
    _c7 = numpy.sin(_c6)
    _c8 = 0.15*_c7
    _c9 = _c8*beta_fdot
    _c10 = _c8*thetadot + _c9
    _c11 = _c10*beta_fdot
    _c12 = _c2 + _c8 + 0.2*numpy.sin(theta)
    _c13 = numpy.cos(_c0)
    _c14 = 0.3*_c13
    _c15 = _c14*alpha_fdot
    _c16 = numpy.cos(_c6)
    _c17 = 0.3*_c16
    _c18 = _c17*beta_fdot
    _c19 = 0.15*_c13
    _c20 = 0.15*_c16
    _c21 = -_c19 - _c20 - 0.2*numpy.cos(theta)
    _c22 = _c19*alpha_fdot
    _c23 = -_c19*thetadot - _c22
    _c24 = _c23*alpha_fdot
    _c25 = _c20*beta_fdot
    _c26 = -_c20*thetadot - _c25
    _c27 = _c26*beta_fdot
    _c28 = 0.3*_c1
    _c29 = _c28*alpha_fdot
    _c30 = 0.3*_c7
    _c31 = _c30*beta_fdot
    out = numpy.zeros(y.shape[:-1] + (2, 23))
    out[..., 0, 2] = _c11 + _c5 + thetadot*(_c12*thetadot + _c3 + _c9)
    out[..., 0, 3] = _c4*thetadot + _c5
    out[..., 0, 4] = _c10*thetadot + _c11
    out[..., 0, 9] = -_c15 - _c18 + 2*_c21*thetadot
    out[..., 0, 10] = -_c14*thetadot - _c15
    out[..., 0, 11] = -_c17*thetadot - _c18
    out[..., 1, 2] = _c24 + _c27 + thetadot*(_c21*thetadot - _c22 - _c25)
    out[..., 1, 3] = _c23*thetadot + _c24
    out[..., 1, 4] = _c26*thetadot + _c27
    out[..., 1, 9] = -2*_c12*thetadot - _c29 - _c31
    out[..., 1, 10] = -_c28*thetadot - _c29
    out[..., 1, 11] = -_c30*thetadot - _c31
    return out


def front_stance_Jdqd_hess(y):
    """Second derivatives of contact acceleration bias J̇q̇ of mode front_stance: (..., 2, 23, 23)."""
    y = numpy.asarray(y, dtype=float)
    theta = y[..., 2]
    alpha_f = y[..., 3]
    beta_f = y[..., 4]
    thetadot = y[..., 9]
    alpha_fdot = y[..., 10]
    beta_fdot = y[..., 11]
    _c0 = alpha_f + theta
    _c1 = numpy.cos(_c0)
    _c2 = 0.15*_c1
    _c3 = _c2*alpha_fdot
    _c4 = _c2*thetadot + _c3
    _c5 = _c4*alpha_fdot
    _c6 = beta_f + theta
    _c7 = numpy.cos(_c6)
    _c8 = 0.15*_c7
    _c9 = _c8*beta_fdot
    _c10 = _c8*thetadot + _c9
    _c11 = _c10*beta_fdot
    _c12 = numpy.cos(theta)
    _c13 = 0.2*_c12 + _c2 + _c8
    _c14 = _c4*thetadot + _c5
    _c15 = _c10*thetadot + _c11
    _c16 = numpy.sin(_c0)
    _c17 = 0.3*_c16
    _c18 = _c17*alpha_fdot
    _c19 = numpy.sin(_c6)
    _c20 = 0.3*_c19
    _c21 = _c20*beta_fdot
    _c22 = numpy.sin(theta)
    _c23 = 0.15*_c16
    _c24 = 0.15*_c19
    _c25 = thetadot*(0.2*_c22 + _c23 + _c24)
    _c26 = _c17*thetadot + _c18
    _c27 = _c20*thetadot + _c21
    _c28 = 0.3*_c1
    _c29 = 0.3*_c7
    _c30 = -_c28
    _c31 = -_c29
    _c32 = _c23*alpha_fdot
    _c33 = _c23*thetadot + _c32
    _c34 = _c33*alpha_fdot
    _c35 = _c24*beta_fdot
    _c36 = _c24*thetadot + _c35
    _c37 = _c36*beta_fdot
    _c38 = _c33*thetadot + _c34
    _c39 = _c36*thetadot + _c37
    _c40 = _c28*alpha_fdot
    _c41 = _c29*beta_fdot
    _c42 = -_c28*thetadot - _c40
    _c43 = -_c29*thetadot - _c41
    _c44 = -_c17
    _c45 = -_c20
    out = numpy.zeros(y.shape[:-1] + (2, 23, 23))
    out[..., 0, 2, 2] = _c11 + _c5 + thetadot*(_c13*thetadot + _c3 + _c9)
    out[..., 0, 2, 3] = out[..., 0, 3, 2] = _c14
    out[..., 0, 2, 4] = out[..., 0, 4, 2] = _c15
    out[..., 0, 2, 9] = out[..., 0, 9, 2] = _c18 + _c21 + 2*_c25
    out[..., 0, 2, 10] = out[..., 0, 10, 2] = _c26
    out[..., 0, 2, 11] = out[..., 0, 11, 2] = _c27
    out[..., 0, 3, 3] = _c14
    out[..., 0, 3, 9] = out[..., 0, 9, 3] = _c26
    out[..., 0, 3, 10] = out[..., 0, 10, 3] = _c26
    out[..., 0, 4, 4] = _c15
    out[..., 0, 4, 9] = out[..., 0, 9, 4] = _c27
    out[..., 0, 4, 11] = out[..., 0, 11, 4] = _c27
    out[..., 0, 9, 9] = -0.4*_c12 - _c28 - _c29
    out[..., 0, 9, 10] = out[..., 0, 10, 9] = _c30
    out[..., 0, 9, 11] = out[..., 0, 11, 9] = _c31
    out[..., 0, 10, 10] = _c30
    out[..., 0, 11, 11] = _c31
    out[..., 1, 2, 2] = _c34 + _c37 + thetadot*(_c25 + _c32 + _c35)
    out[..., 1, 2, 3] = out[..., 1, 3, 2] = _c38
    out[..., 1, 2, 4] = out[..., 1, 4, 2] = _c39
    out[..., 1, 2, 9] = out[..., 1, 9, 2] = -2*_c13*thetadot - _c40 - _c41
    out[..., 1, 2, 10] = out[..., 1, 10, 2] = _c42
    out[..., 1, 2, 11] = out[..., 1, 11, 2] = _c43
    out[..., 1, 3, 3] = _c38
    out[..., 1, 3, 9] = out[..., 1, 9, 3] = _c42
    out[..., 1, 3, 10] = out[..., 1, 10, 3] = _c42
    out[..., 1, 4, 4] = _c39
    out[..., 1, 4, 9] = out[..., 1, 9, 4] = _c43
    out[..., 1, 4, 11] = out[..., 1, 11, 4] = _c43
    out[..., 1, 9, 9] = -_c17 - _c20 - 0.4*_c22
    out[..., 1, 9, 10] = out[..., 1, 10, 9] = _c44
    out[..., 1, 9, 11] = out[..., 1, 11, 9] = _c45
    out[..., 1, 10, 10] = _c44
    out[..., 1, 11, 11] = _c45
    return out


def front_stance_Jdqd_point(y, out):
    """contact acceleration bias J̇q̇ of mode front_stance at one point y, into out (2,)."""
    theta = y[2]
    alpha_f = y[3]
    beta_f = y[4]
    thetadot = y[9]
    alpha_fdot = y[10]
    beta_fdot = y[11]
    _c0 = alpha_f + theta
    _c1 = 0.15*numpy.cos(_c0)
    _c2 = _c1*alpha_fdot
    _c3 = beta_f + theta
    _c4 = 0.15*numpy.cos(_c3)
    _c5 = _c4*beta_fdot
    _c6 = 0.15*numpy.sin(_c0)
    _c7 = _c6*alpha_fdot
    _c8 = 0.15*numpy.sin(_c3)
    _c9 = _c8*beta_fdot
    out[0] = alpha_fdot*(-_c1*thetadot - _c2) + beta_fdot*(-_c4*thetadot - _c5) + thetadot*(-_c2 - _c5 + thetadot*(-_c1 - _c4 - 0.2*numpy.cos(theta)))
    out[1] = alpha_fdot*(-_c6*thetadot - _c7) + beta_fdot*(-_c8*thetadot - _c9) + thetadot*(-_c7 - _c9 + thetadot*(-_c6 - _c8 - 0.2*numpy.sin(theta)))


front_stance_Jdqd_jac_directions = (2, 3, 4, 9, 10, 11)
front_stance_Jdqd_hess_pairs = (48, 49, 50, 55, 56, 57, 71, 72, 78, 79, 94, 96, 101, 103, 209, 210, 211, 216, 217, 218, 232, 233, 239, 240, 255, 257, 262, 264)


def front_stance_Jdqd_hess_compact(y):
    """Second derivatives of contact acceleration bias J̇q̇ of mode front_stance on front_stance_Jdqd_hess_pairs: (..., 2, 28)."""
    y = numpy.asarray(y, dtype=float)
    theta = y[..., 2]
    alpha_f = y[..., 3]
    beta_f = y[..., 4]
    thetadot = y[..., 9]
    alpha_fdot = y[..., 10]
    beta_fdot = y[..., 11]
    _c0 = alpha_f + theta
    _c1 = numpy.cos(_c0)
    _c2 = 0.15*_c1
    _c3 = _c2*alpha_fdot
    _c4 = _c2*thetadot + _c3
    _c5 = _c4*alpha_fdot
    _c6 = beta_f + theta
    _c7 = numpy.cos(_c6)
    _c8 = 0.15*_c7
    _c9 = _c8*beta_fdot
    _c10 = _c8*thetadot + _c9
    _c11 = _c10*beta_fdot
    _c12 = numpy.cos(theta)
    _c13 = 0.2*_c12 + _c2 + _c8
    _c14 = _c4*thetadot + _c5
    _c15 = _c10*thetadot + _c11
    _c16 = numpy.sin(_c0)
    _c17 = 0.3*_c16
    _c18 = _c17*alpha_fdot
    _c19 = numpy.sin(_c6)
    _c20 = 0.3*_c19
    _c21 = _c20*beta_fdot
    _c22 = numpy.sin(theta)
    _c23 = 0.15*_c16
    _c24 = 0.15*_c19
    _c25 = thetadot*(0.2*_c22 + _c23 + _c24)
    _c26 = _c17*thetadot + _c18
    _c27 = _c20*thetadot + _c21
    _c28 = 0.3*_c1
    _c29 = 0.3*_c7
    _c30 = -_c28
    _c31 = -_c29
    _c32 = _c23*alpha_fdot
    _c33 = _c23*thetadot + _c32
    _c34 = _c33*alpha_fdot
    _c35 = _c24*beta_fdot
    _c36 = _c24*thetadot + _c35
    _c37 = _c36*beta_fdot
    _c38 = _c33*thetadot + _c34
    _c39 = _c36*thetadot + _c37
    _c40 = _c28*alpha_fdot
    _c41 = _c29*beta_fdot
    _c42 = -_c28*thetadot - _c40
    _c43 = -_c29*thetadot - _c41
    _c44 = -_c17
    _c45 = -_c20
    out = numpy.zeros(y.shape[:-1] + (2, 28))
    out[..., 0, 0] = _c11 + _c5 + thetadot*(_c13*thetadot + _c3 + _c9)
    out[..., 0, 1] = out[..., 0, 6] = _c14
    out[..., 0, 2] = out[..., 0, 10] = _c15
    out[..., 0, 3] = out[..., 0, 14] = _c18 + _c21 + 2*_c25
    out[..., 0, 4] = out[..., 0, 20] = _c26
    out[..., 0, 5] = out[..., 0, 24] = _c27
    out[..., 0, 7] = _c14
    out[..., 0, 8] = out[..., 0, 15] = _c26
    out[..., 0, 9] = out[..., 0, 21] = _c26
    out[..., 0, 11] = _c15
    out[..., 0, 12] = out[..., 0, 16] = _c27
    out[..., 0, 13] = out[..., 0, 25] = _c27
    out[..., 0, 17] = -0.4*_c12 - _c28 - _c29
    out[..., 0, 18] = out[..., 0, 22] = _c30
    out[..., 0, 19] = out[..., 0, 26] = _c31
    out[..., 0, 23] = _c30
    out[..., 0, 27] = _c31
    out[..., 1, 0] = _c34 + _c37 + thetadot*(_c25 + _c32 + _c35)
    out[..., 1, 1] = out[..., 1, 6] = _c38
    out[..., 1, 2] = out[..., 1, 10] = _c39
    out[..., 1, 3] = out[..., 1, 14] = -2*_c13*thetadot - _c40 - _c41
    out[..., 1, 4] = out[..., 1, 20] = _c42
    out[..., 1, 5] = out[..., 1, 24] = _c43
    out[..., 1, 7] = _c38
    out[..., 1, 8] = out[..., 1, 15] = _c42
    out[..., 1, 9] = out[..., 1, 21] = _c42
    out[..., 1, 11] = _c39
    out[..., 1, 12] = out[..., 1, 16] = _c43
    out[..., 1, 13] = out[..., 1, 25] = _c43
    out[..., 1, 17] = -_c17 - _c20 - 0.4*_c22
    out[..., 1, 18] = out[..., 1, 22] = _c44
    out[..., 1, 19] = out[..., 1, 26] = _c45
    out[..., 1, 23] = _c44
    out[..., 1, 27] = _c45
    return out


def front_stance_c(y):
    """constraints of mode front_stance: shape (..., 4)."""
    y = numpy.asarray(y, dtype=float)
    z = y[..., 1]
    theta = y[..., 2]
    alpha_r = y[..., 5]
    beta_r = y[..., 6]
    front_Fx = y[..., 23]
    front_Fz = y[..., 24]
    out = numpy.zeros(y.shape[:-1] + (4,))
    out[..., 0] = front_Fz
    out[..., 1] = front_Fx + 0.5*front_Fz
    out[..., 2] = -front_Fx + 0.5*front_Fz
    out[..., 3] = z - 0.2*numpy.sin(theta) + 0.15*numpy.sin(alpha_r + theta) + 0.15*numpy.sin(beta_r + theta)
    return out


def front_stance_c_jac(y):
    """Jacobian of constraints of mode front_stance in the arguments: (..., 4, 25)."""
    y = numpy.asarray(y, dtype=float)
    theta = y[..., 2]
    alpha_r = y[..., 5]
    beta_r = y[..., 6]
    _c0 = 0.15*numpy.cos(alpha_r + theta)
    _c1 = 0.15*numpy.cos(beta_r + theta)
    out = numpy.zeros(y.shape[:-1] + (4, 25))
    out[..., 0, 24] = 1
    out[..., 1, 23] = 1
    out[..., 1, 24] = 0.5
    out[..., 2, 23] = -1
    out[..., 2, 24] = 0.5
    out[..., 3, 1] = 1
    out[..., 3, 2] = _c0 + _c1 - 0.2*numpy.cos(theta)
    out[..., 3, 5] = _c0
    out[..., 3, 6] = _c1
    return out


def front_stance_c_hess(y):
    """Second derivatives of constraints of mode front_stance: (..., 4, 25, 25)."""
    y = numpy.asarray(y, dtype=float)
    theta = y[..., 2]
    alpha_r = y[..., 5]
    beta_r = y[..., 6]
    _c0 = 0.15*numpy.sin(alpha_r + theta)
    _c1 = 0.15*numpy.sin(beta_r + theta)
    _c2 = -_c0
    _c3 = -_c1
    out = numpy.zeros(y.shape[:-1] + (4, 25, 25))
    out[..., 3, 2, 2] = -_c0 - _c1 + 0.2*numpy.sin(theta)
    out[..., 3, 2, 5] = out[..., 3, 5, 2] = _c2
    out[..., 3, 2, 6] = out[..., 3, 6, 2] = _c3
    out[..., 3, 5, 5] = _c2
    out[..., 3, 6, 6] = _c3
    return out


def front_stance_c_point(y, out):
    """constraints of mode front_stance at one point y, into out (4,)."""
    z = y[1]
    theta = y[2]
    alpha_r = y[5]
    beta_r = y[6]
    front_Fx = y[23]
    front_Fz = y[24]
    out[0] = front_Fz
    out[1] = front_Fx + 0.5*front_Fz
    out[2] = -front_Fx + 0.5*front_Fz
    out[3] = z - 0.2*numpy.sin(theta) + 0.15*numpy.sin(alpha_r + theta) + 0.15*numpy.sin(beta_r + theta)


front_stance_c_jac_directions = (1, 2, 5, 6, 23, 24)
front_stance_c_hess_pairs = (52, 55, 56, 127, 130, 152, 156)


def front_stance_c_hess_compact(y):
    """Second derivatives of constraints of mode front_stance on front_stance_c_hess_pairs: (..., 4, 7)."""
    y = numpy.asarray(y, dtype=float)
    theta = y[..., 2]
    alpha_r = y[..., 5]
    beta_r = y[..., 6]
    _c0 = 0.15*numpy.sin(alpha_r + theta)
    _c1 = 0.15*numpy.sin(beta_r + theta)
    _c2 = -_c0
    _c3 = -_c1
    out = numpy.zeros(y.shape[:-1] + (4, 7))
    out[..., 3, 0] = -_c0 - _c1 + 0.2*numpy.sin(theta)
    out[..., 3, 1] = out[..., 3, 3] = _c2
    out[..., 3, 2] = out[..., 3, 5] = _c3
    out[..., 3, 4] = _c2
    out[..., 3, 6] = _c3
    return out


# mass matrix of mode double_stance (row-major): identical to flight_M
double_stance_M = flight_M
double_stance_M_jac = flight_M_jac
double_stance_M_hess = flight_M_hess
double_stance_M_point = flight_M_point
double_stance_M_jac_directions = flight_M_jac_directions
double_stance_M_hess_pairs = flight_M_hess_pairs
double_stance_M_hess_compact = flight_M_hess_compact


# generalised forces of mode double_stance: identical to flight_Q
double_stance_Q = flight_Q
double_stance_Q_jac = flight_Q_jac
double_stance_Q_hess = flight_Q_hess
double_stance_Q_point = flight_Q_point
double_stance_Q_jac_directions = flight_Q_jac_directions
double_stance_Q_hess_pairs = flight_Q_hess_pairs
double_stance_Q_hess_compact = flight_Q_hess_compact


def double_stance_J(y):
    """contact Jacobian of mode double_stance (row-major): shape (..., 28)."""
    y = numpy.asarray(y, dtype=float)
    theta = y[..., 2]
    alpha_f = y[..., 3]
    beta_f = y[..., 4]
    alpha_r = y[..., 5]
    beta_r = y[..., 6]
    _c0 = 0.2*numpy.sin(theta)
    _c1 = alpha_f + theta
    _c2 = 0.15*numpy.sin(_c1)
    _c3 = beta_f + theta
    _c4 = 0.15*numpy.sin(_c3)
    _c5 = 0.2*numpy.cos(theta)
    _c6 = 0.15*numpy.cos(_c1)
    _c7 = 0.15*numpy.cos(_c3)
    _c8 = alpha_r + theta
    _c9 = 0.15*numpy.sin(_c8)
    _c10 = beta_r + theta
    _c11 = 0.15*numpy.sin(_c10)
    _c12 = 0.15*numpy.cos(_c8)
    _c13 = 0.15*numpy.cos(_c10)
    out = numpy.zeros(y.shape[:-1] + (28,))
    out[..., 0] = 1
    out[..., 2] = -_c0 - _c2 - _c4
    out[..., 3] = -_c2
    out[..., 4] = -_c4
    out[..., 8] = 1
    out[..., 9] = _c5 + _c6 + _c7
    out[..., 10] = _c6
    out[..., 11] = _c7
    out[..., 14] = 1
    out[..., 16] = _c0 - _c11 - _c9
    out[..., 19] = -_c9
    out[..., 20] = -_c11
    out[..., 22] = 1
    out[..., 23] = _c12 + _c13 - _c5
    out[..., 26] = _c12
    out[..., 27] = _c13
    return out


def double_stance_J_jac(y):
    """Jacobian of contact Jacobian of mode double_stance (row-major) in the arguments: (..., 28, 23)."""
    y = numpy.asarray(y, dtype=float)
    theta = y[..., 2]
    alpha_f = y[..., 3]
    beta_f = y[..., 4]
    alpha_r = y[..., 5]
    beta_r = y[..., 6]
    _c0 = 0.2*numpy.cos(theta)
    _c1 = alpha_f + theta
    _c2 = 0.15*numpy.cos(_c1)
    _c3 = beta_f + theta
    _c4 = 0.15*numpy.cos(_c3)
    _c5 = -_c2
    _c6 = -_c4
    _c7 = 0.2*numpy.sin(theta)
    _c8 = 0.15*numpy.sin(_c1)
    _c9 = 0.15*numpy.sin(_c3)
    _c10 = -_c8
    _c11 = -_c9
    _c12 = alpha_r + theta
    _c13 = 0.15*numpy.cos(_c12)
    _c14 = beta_r + theta
    _c15 = 0.15*numpy.cos(_c14)
    _c16 = -_c13
    _c17 = -_c15
    _c18 = 0.15*numpy.sin(_c12)
    _c19 = 0.15*numpy.sin(_c14)
    _c20 = -_c18
    _c21 = -_c19
    out = numpy.zeros(y.shape[:-1] + (28, 23))
    out[..., 2, 2] = -_c0 - _c2 - _c4
    out[..., 2, 3] = _c5
    out[..., 2, 4] = _c6
    out[..., 3, 2] = _c5
    out[..., 3, 3] = _c5
    out[..., 4, 2] = _c6
    out[..., 4, 4] = _c6
    out[..., 9, 2] = -_c7 - _c8 - _c9
    out[..., 9, 3] = _c10
    out[..., 9, 4] = _c11
    out[..., 10, 2] = _c10
    out[..., 10, 3] = _c10
    out[..., 11, 2] = _c11
    out[..., 11, 4] = _c11
    out[..., 16, 2] = _c0 - _c13 - _c15
    out[..., 16, 5] = _c16
    out[..., 16, 6] = _c17
    out[..., 19, 2] = _c16
    out[..., 19, 5] = _c16
    out[..., 20, 2] = _c17
    out[..., 20, 6] = _c17
    out[..., 23, 2] = -_c18 - _c19 + _c7
    out[..., 23, 5] = _c20
    out[..., 23, 6] = _c21
    out[..., 26, 2] = _c20
    out[..., 26, 5] = _c20
    out[..., 27, 2] = _c21
    out[..., 27, 6] = _c21
    return out


def double_stance_J_hess(y):
    """Second derivatives of contact Jacobian of mode double_stance (row-major): (..., 28, 23, 23)."""
    y = numpy.asarray(y, dtype=float)
    theta = y[..., 2]
    alpha_f = y[..., 3]
    beta_f = y[..., 4]
    alpha_r = y[..., 5]
    beta_r = y[..., 6]
    _c0 = 0.2*numpy.sin(theta)
    _c1 = alpha_f + theta
    _c2 = 0.15*numpy.sin(_c1)
    _c3 = beta_f + theta
    _c4 = 0.15*numpy.sin(_c3)
    _c5 = 0.2*numpy.cos(theta)
    _c6 = 0.15*numpy.cos(_c1)
    _c7 = 0.15*numpy.cos(_c3)
    _c8 = -_c6
    _c9 = -_c7
    _c10 = alpha_r + theta
    _c11 = 0.15*numpy.sin(_c10)
    _c12 = beta_r + theta
    _c13 = 0.15*numpy.sin(_c12)
    _c14 = 0.15*numpy.cos(_c10)
    _c15 = 0.15*numpy.cos(_c12)
    _c16 = -_c14
    _c17 = -_c15
    out = numpy.zeros(y.shape[:-1] + (28, 23, 23))
    out[..., 2, 2, 2] = _c0 + _c2 + _c4
    out[..., 2, 2, 3] = out[..., 2, 3, 2] = _c2
    out[..., 2, 2, 4] = out[..., 2, 4, 2] = _c4
    out[..., 2, 3, 3] = _c2
    out[..., 2, 4, 4] = _c4
    out[..., 3, 2, 2] = _c2
    out[..., 3, 2, 3] = out[..., 3, 3, 2] = _c2
    out[..., 3, 3, 3] = _c2
    out[..., 4, 2, 2] = _c4
    out[..., 4, 2, 4] = out[..., 4, 4, 2] = _c4
    out[..., 4, 4, 4] = _c4
    out[..., 9, 2, 2] = -_c5 - _c6 - _c7
    out[..., 9, 2, 3] = out[..., 9, 3, 2] = _c8
    out[..., 9, 2, 4] = out[..., 9, 4, 2] = _c9
    out[..., 9, 3, 3] = _c8
    out[..., 9, 4, 4] = _c9
    out[..., 10, 2, 2] = _c8
    out[..., 10, 2, 3] = out[..., 10, 3, 2] = _c8
    out[..., 10, 3, 3] = _c8
    out[..., 11, 2, 2] = _c9
    out[..., 11, 2, 4] = out[..., 11, 4, 2] = _c9
    out[..., 11, 4, 4] = _c9
    out[..., 16, 2, 2] = -_c0 + _c11 + _c13
    out[..., 16, 2, 5] = out[..., 16, 5, 2] = _c11
    out[..., 16, 2, 6] = out[..., 16, 6, 2] = _c13
    out[..., 16, 5, 5] = _c11
    out[..., 16, 6, 6] = _c13
    out[..., 19, 2, 2] = _c11
    out[..., 19, 2, 5] = out[..., 19, 5, 2] = _c11
    out[..., 19, 5, 5] = _c11
    out[..., 20, 2, 2] = _c13
    out[..., 20, 2, 6] = out[..., 20, 6, 2] = _c13
    out[..., 20, 6, 6] = _c13
    out[..., 23, 2, 2] = -_c14 - _c15 + _c5
    out[..., 23, 2, 5] = out[..., 23, 5, 2] = _c16
    out[..., 23, 2, 6] = out[..., 23, 6, 2] = _c17
    out[..., 23, 5, 5] = _c16
    out[..., 23, 6, 6] = _c17
    out[..., 26, 2, 2] = _c16
    out[..., 26, 2, 5] = out[..., 26, 5, 2] = _c16
    out[..., 26, 5, 5] = _c16
    out[..., 27, 2, 2] = _c17
    out[..., 27, 2, 6] = out[..., 27, 6, 2] = _c17
    out[..., 27, 6, 6] = _c17
    return out


def double_stance_J_point(y, out):
    """contact Jacobian of mode double_stance (row-major) at one point y, into out (28,)."""
    theta = y[2]
    alpha_f = y[3]
    beta_f = y[4]
    alpha_r = y[5]
    beta_r = y[6]
    _c0 = 0.2*numpy.sin(theta)
    _c1 = alpha_f + theta
    _c2 = 0.15*numpy.sin(_c1)
    _c3 = beta_f + theta
    _c4 = 0.15*numpy.sin(_c3)
    _c5 = 0.2*numpy.cos(theta)
    _c6 = 0.15*numpy.cos(_c1)
    _c7 = 0.15*numpy.cos(_c3)
    _c8 = alpha_r + theta
    _c9 = 0.15*numpy.sin(_c8)
    _c10 = beta_r + theta
    _c11 = 0.15*numpy.sin(_c10)
    _c12 = 0.15*numpy.cos(_c8)
    _c13 = 0.15*numpy.cos(_c10)
    out[0] = 1
    out[1] = 0
    out[2] = -_c0 - _c2 - _c4
    out[3] = -_c2
    out[4] = -_c4
    out[5] = 0
    out[6] = 0
    out[7] = 0
    out[8] = 1
    out[9] = _c5 + _c6 + _c7
    out[10] = _c6
    out[11] = _c7
    out[12] = 0
    out[13] = 0
    out[14] = 1
    out[15] = 0
    out[16] = _c0 - _c11 - _c9
    out[17] = 0
    out[18] = 0
    out[19] = -_c9
    out[20] = -_c11
    out[21] = 0
    out[22] = 1
    out[23] = _c12 + _c13 - _c5
    out[24] = 0
    out[25] = 0
    out[26] = _c12
    out[27] = _c13


double_stance_J_jac_directions = (2, 3, 4, 5, 6)
double_stance_J_hess_pairs = (48, 49, 50, 51, 52, 71, 72, 94, 96, 117, 120, 140, 144)


def double_stance_J_hess_compact(y):
    """Second derivatives of contact Jacobian of mode double_stance (row-major) on double_stance_J_hess_pairs: (..., 28, 13)."""
    y = numpy.asarray(y, dtype=float)
    theta = y[..., 2]
    alpha_f = y[..., 3]
    beta_f = y[..., 4]
    alpha_r = y[..., 5]
    beta_r = y[..., 6]
    _c0 = 0.2*numpy.sin(theta)
    _c1 = alpha_f + theta
    _c2 = 0.15*numpy.sin(_c1)
    _c3 = beta_f + theta
    _c4 = 0.15*numpy.sin(_c3)
    _c5 = 0.2*numpy.cos(theta)
    _c6 = 0.15*numpy.cos(_c1)
    _c7 = 0.15*numpy.cos(_c3)
    _c8 = -_c6
    _c9 = -_c7
    _c10 = alpha_r + theta
    _c11 = 0.15*numpy.sin(_c10)
    _c12 = beta_r + theta
    _c13 = 0.15*numpy.sin(_c12)
    _c14 = 0.15*numpy.cos(_c10)
    _c15 = 0.15*numpy.cos(_c12)
    _c16 = -_c14
    _c17 = -_c15
    out = numpy.zeros(y.shape[:-1] + (28, 13))
    out[..., 2, 0] = _c0 + _c2 + _c4
    out[..., 2, 1] = out[..., 2, 5] = _c2
    out[..., 2, 2] = out[..., 2, 7] = _c4
    out[..., 2, 6] = _c2
    out[..., 2, 8] = _c4
    out[..., 3, 0] = _c2
    out[..., 3, 1] = out[..., 3, 5] = _c2
    out[..., 3, 6] = _c2
    out[..., 4, 0] = _c4
    out[..., 4, 2] = out[..., 4, 7] = _c4
    out[..., 4, 8] = _c4
    out[..., 9, 0] = -_c5 - _c6 - _c7
    out[..., 9, 1] = out[..., 9, 5] = _c8
    out[..., 9, 2] = out[..., 9, 7] = _c9
    out[..., 9, 6] = _c8
    out[..., 9, 8] = _c9
    out[..., 10, 0] = _c8
    out[..., 10, 1] = out[..., 10, 5] = _c8
    out[..., 10, 6] = _c8
    out[..., 11, 0] = _c9
    out[..., 11, 2] = out[..., 11, 7] = _c9
    out[..., 11, 8] = _c9
    out[..., 16, 0] = -_c0 + _c11 + _c13
    out[..., 16, 3] = out[..., 16, 9] = _c11
    out[..., 16, 4] = out[..., 16, 11] = _c13
    out[..., 16, 10] = _c11
    out[..., 16, 12] = _c13
    out[..., 19, 0] = _c11
    out[..., 19, 3] = out[..., 19, 9] = _c11
    out[..., 19, 10] = _c11
    out[..., 20, 0] = _c13
    out[..., 20, 4] = out[..., 20, 11] = _c13
    out[..., 20, 12] = _c13
    out[..., 23, 0] = -_c14 - _c15 + _c5
    out[..., 23, 3] = out[..., 23, 9] = _c16
    out[..., 23, 4] = out[..., 23, 11] = _c17
    out[..., 23, 10] = _c16
    out[..., 23, 12] = _c17
    out[..., 26, 0] = _c16
    out[..., 26, 3] = out[..., 26, 9] = _c16
    out[..., 26, 10] = _c16
    out[..., 27, 0] = _c17
    out[..., 27, 4] = out[..., 27, 11] = _c17
    out[..., 27, 12] = _c17
    return out


def double_stance_Jdqd(y):
    """contact acceleration bias J̇q̇ of mode double_stance: shape (..., 4)."""
    y = numpy.asarray(y, dtype=float)
    theta = y[..., 2]
    alpha_f = y[..., 3]
    beta_f = y[..., 4]
    alpha_r = y[..., 5]
    beta_r = y[..., 6]
    thetadot = y[..., 9]
    alpha_fdot = y[..., 10]
    beta_fdot = y[..., 11]
    alpha_rdot = y[..., 12]
    beta_rdot = y[..., 13]
    _c0 = alpha_f + theta
    _c1 = 0.15*numpy.cos(_c0)
    _c2 = _c1*alpha_fdot
    _c3 = beta_f + theta
    _c4 = 0.15*numpy.cos(_c3)
    _c5 = _c4*beta_fdot
    _c6 = 0.2*numpy.cos(theta)
    _c7 = 0.15*numpy.sin(_c0)
    _c8 = _c7*alpha_fdot
    _c9 = 0.15*numpy.sin(_c3)
    _c10 = _c9*beta_fdot
    _c11 = 0.2*numpy.sin(theta)
    _c12 = alpha_r + theta
    _c13 = 0.15*numpy.cos(_c12)
    _c14 = _c13*alpha_rdot
    _c15 = beta_r + theta
    _c16 = 0.15*numpy.cos(_c15)
    _c17 = _c16*beta_rdot
    _c18 = 0.15*numpy.sin(_c12)
    _c19 = _c18*alpha_rdot
    _c20 = 0.15*numpy.sin(_c15)
    _c21 = _c20*beta_rdot
    out = numpy.zeros(y.shape[:-1] + (4,))
    out[..., 0] = alpha_fdot*(-_c1*thetadot - _c2) + beta_fdot*(-_c4*thetadot - _c5) + thetadot*(-_c2 - _c5 + thetadot*(-_c1 - _c4 - _c6))
    out[..., 1] = alpha_fdot*(-_c7*thetadot - _c8) + beta_fdot*(-_c10 - _c9*thetadot) + thetadot*(-_c10 - _c8 + thetadot*(-_c11 - _c7 - _c9))
    out[..., 2] = alpha_rdot*(-_c13*thetadot - _c14) + beta_rdot*(-_c16*thetadot - _c17) + thetadot*(-_c14 - _c17 + thetadot*(-_c13 - _c16 + _c6))
    out[..., 3] = alpha_rdot*(-_c18*thetadot - _c19) + beta_rdot*(-_c20*thetadot - _c21) + thetadot*(-_c19 - _c21 + thetadot*(_c11 - _c18 - _c20))
    return out


def double_stance_Jdqd_jac(y):
    """Jacobian of contact acceleration bias J̇q̇ of mode double_stance in the arguments: (..., 4, 23)."""
    y = numpy.asarray(y, dtype=float)
    theta = y[..., 2]
    alpha_f = y[..., 3]
    beta_f = y[..., 4]
    alpha_r = y[..., 5]
    beta_r = y[..., 6]
    thetadot = y[..., 9]
    alpha_fdot = y[..., 10]
    beta_fdot = y[..., 11]
    alpha_rdot = y[..., 12]
    beta_rdot = y[..., 13]
    _c0 = alpha_f + theta
    _c1 = numpy.sin(_c0)
    _c2 = 0.15*_c1
    _c3 = _c2*alpha_fdot
    _c4 = _c2*thetadot + _c3
    _c5 = _c4*alpha_fdot
    _c6 = beta_f + theta
    _c7 = numpy.sin(_c6)
    _c8 = 0.15*_c7
    _c9 = _c8*beta_fdot
    _c10 = _c8*thetadot + _c9
    _c11 = _c10*beta_fdot
    _c12 = 0.2*numpy.sin(theta)
    _c13 = _c12 + _c2 + _c8
    _c14 = numpy.cos(_c0)
    _c15 = 0.3*_c14
    _c16 = _c15*alpha_fdot
    _c17 = numpy.cos(_c6)
    _c18 = 0.3*_c17
    _c19 = _c18*beta_fdot
    _c20 = 0.2*numpy.cos(theta)
    _c21 = 0.15*_c14
    _c22 = 0.15*_c17
    _c23 = -_c20 - _c21 - _c22
    _c24 = _c21*alpha_fdot
    _c25 = -_c21*thetadot - _c24
    _c26 = _c25*alpha_fdot
    _c27 = _c22*beta_fdot
    _c28 = -_c22*thetadot - _c27
    _c29 = _c28*beta_fdot
    _c30 = 0.3*_c1
    _c31 = _c30*alpha_fdot
    _c32 = 0.3*_c7
    _c33 = _c32*beta_fdot
    _c34 = alpha_r + theta
    _c35 = numpy.sin(_c34)
    _c36 = 0.15*_c35
    _c37 = _c36*alpha_rdot
    _c38 = _c36*thetadot + _c37
    _c39 = _c38*alpha_rdot
    _c40 = beta_r + theta
    _c41 = numpy.sin(_c40)
    _c42 = 0.15*_c41
    _c43 = _c42*beta_rdot
    _c44 = _c42*thetadot + _c43
    _c45 = _c44*beta_rdot
    _c46 = -_c12 + _c36 + _c42
    _c47 = numpy.cos(_c34)
    _c48 = 0.3*_c47
    _c49 = _c48*alpha_rdot
    _c50 = numpy.cos(_c40)
    _c51 = 0.3*_c50
    _c52 = _c51*beta_rdot
    _c53 = 0.15*_c47
    _c54 = 0.15*_c50
    _c55 = _c20 - _c53 - _c54
    _c56 = _c53*alpha_rdot
    _c57 = -_c53*thetadot - _c56
    _c58 = _c57*alpha_rdot
    _c59 = _c54*beta_rdot
    _c60 = -_c54*thetadot - _c59
    _c61 = _c60*beta_rdot
    _c62 = 0.3*_c35
    _c63 = _c62*alpha_rdot
    _c64 = 0.3*_c41
    _c65 = _c64*beta_rdot
    out = numpy.zeros(y.shape[:-1] + (4, 23))
    out[..., 0, 2] = _c11 + _c5 + thetadot*(_c13*thetadot + _c3 + _c9)
    out[..., 0, 3] = _c4*thetadot + _c5
    out[..., 0, 4] = _c10*thetadot + _c11
    out[..., 0, 9] = -_c16 - _c19 + 2*_c23*thetadot
    out[..., 0, 10] = -_c15*thetadot - _c16
    out[..., 0, 11] = -_c18*thetadot - _c19
    out[..., 1, 2] = _c26 + _c29 + thetadot*(_c23*thetadot - _c24 - _c27)
    out[..., 1, 3] = _c25*thetadot + _c26
    out[..., 1, 4] = _c28*thetadot + _c29
    out[..., 1, 9] = -2*_c13*thetadot - _c31 - _c33
    out[..., 1, 10] = -_c30*thetadot - _c31
    out[..., 1, 11] = -_c32*thetadot - _c33
    out[..., 2, 2] = _c39 + _c45 + thetadot*(_c37 + _c43 + _c46*thetadot)
    out[..., 2, 5] = _c38*thetadot + _c39
    out[..., 2, 6] = _c44*thetadot + _c45
    out[..., 2, 9] = -_c49 - _c52 + 2*_c55*thetadot
    out[..., 2, 12] = -_c48*thetadot - _c49
    out[..., 2, 13] = -_c51*thetadot - _c52
    out[..., 3, 2] = _c58 + _c61 + thetadot*(_c55*thetadot - _c56 - _c59)
    out[..., 3, 5] = _c57*thetadot + _c58
    out[..., 3, 6] = _c60*thetadot + _c61
    out[..., 3, 9] = -2*_c46*thetadot - _c63 - _c65
    out[..., 3, 12] = -_c62*thetadot - _c63
    out[..., 3, 13] = -_c64*thetadot - _c65
    return out


def double_stance_Jdqd_hess(y):
    """Second derivatives of contact acceleration bias J̇q̇ of mode double_stance: (..., 4, 23, 23)."""
    y = numpy.asarray(y, dtype=float)
    theta = y[..., 2]
    alpha_f = y[..., 3]
    beta_f = y[..., 4]
    alpha_r = y[..., 5]
    beta_r = y[..., 6]
    thetadot = y[..., 9]
    alpha_fdot = y[..., 10]
    beta_fdot = y[..., 11]
    alpha_rdot = y[..., 12]
    beta_rdot = y[..., 13]
    _c0 = alpha_f + theta
    _c1 = numpy.cos(_c0)
    _c2 = 0.15*_c1
    _c3 = _c2*alpha_fdot
    _c4 = _c2*thetadot + _c3
    _c5 = _c4*alpha_fdot
    _c6 = beta_f + theta
    _c7 = numpy.cos(_c6)
    _c8 = 0.15*_c7
    _c9 = _c8*beta_fdot
    _c10 = _c8*thetadot + _c9
    _c11 = _c10*beta_fdot
    _c12 = numpy.cos(theta)
    _c13 = 0.2*_c12
    _c14 = _c13 + _c2 + _c8
    _c15 = _c4*thetadot + _c5
    _c16 = _c10*thetadot + _c11
    _c17 = numpy.sin(_c0)
    _c18 = 0.3*_c17
    _c19 = _c18*alpha_fdot
    _c20 = numpy.sin(_c6)
    _c21 = 0.3*_c20
    _c22 = _c21*beta_fdot
    _c23 = numpy.sin(theta)
    _c24 = 0.2*_c23
    _c25 = 0.15*_c17
    _c26 = 0.15*_c20
    _c27 = thetadot*(_c24 + _c25 + _c26)
    _c28 = _c18*thetadot + _c19
    _c29 = _c21*thetadot + _c22
    _c30 = 0.4*_c12
    _c31 = 0.3*_c1
    _c32 = 0.3*_c7
    _c33 = -_c31
    _c34 = -_c32
    _c35 = _c25*alpha_fdot
    _c36 = _c25*thetadot + _c35
    _c37 = _c36*alpha_fdot
    _c38 = _c26*beta_fdot
    _c39 = _c26*thetadot + _c38
    _c40 = _c39*beta_fdot
    _c41 = _c36*thetadot + _c37
    _c42 = _c39*thetadot + _c40
    _c43 = _c31*alpha_fdot
    _c44 = _c32*beta_fdot
    _c45 = -_c31*thetadot - _c43
    _c46 = -_c32*thetadot - _c44
    _c47 = 0.4*_c23
    _c48 = -_c18
    _c49 = -_c21
    _c50 = alpha_r + theta
    _c51 = numpy.cos(_c50)
    _c52 = 0.15*_c51
    _c53 = _c52*alpha_rdot
    _c54 = _c52*thetadot + _c53
    _c55 = _c54*alpha_rdot
    _c56 = beta_r + theta
    _c57 = numpy.cos(_c56)
    _c58 = 0.15*_c57
    _c59 = _c58*beta_rdot
    _c60 = _c58*thetadot + _c59
    _c61 = _c60*beta_rdot
    _c62 = -_c13 + _c52 + _c58
    _c63 = _c54*thetadot + _c55
    _c64 = _c60*thetadot + _c61
    _c65 = numpy.sin(_c50)
    _c66 = 0.3*_c65
    _c67 = _c66*alpha_rdot
    _c68 = numpy.sin(_c56)
    _c69 = 0.3*_c68
    _c70 = _c69*beta_rdot
    _c71 = 0.15*_c65
    _c72 = 0.15*_c68
    _c73 = thetadot*(-_c24 + _c71 + _c72)
    _c74 = _c66*thetadot + _c67
    _c75 = _c69*thetadot + _c70
    _c76 = 0.3*_c51
    _c77 = 0.3*_c57
    _c78 = -_c76
    _c79 = -_c77
    _c80 = _c71*alpha_rdot
    _c81 = _c71*thetadot + _c80
    _c82 = _c81*alpha_rdot
    _c83 = _c72*beta_rdot
    _c84 = _c72*thetadot + _c83
    _c85 = _c84*beta_rdot
    _c86 = _c81*thetadot + _c82
    _c87 = _c84*thetadot + _c85
    _c88 = _c76*alpha_rdot
    _c89 = _c77*beta_rdot
    _c90 = -_c76*thetadot - _c88
    _c91 = -_c77*thetadot - _c89
    _c92 = -_c66
    _c93 = -_c69
    out = numpy.zeros(y.shape[:-1] + (4, 23, 23))
    out[..., 0, 2, 2] = _c11 + _c5 + thetadot*(_c14*thetadot + _c3 + _c9)
    out[..., 0, 2, 3] = out[..., 0, 3, 2] = _c15
    out[..., 0, 2, 4] = out[..., 0, 4, 2] = _c16
    out[..., 0, 2, 9] = out[..., 0, 9, 2] = _c19 + _c22 + 2*_c27
    out[..., 0, 2, 10] = out[..., 0, 10, 2] = _c28
    out[..., 0, 2, 11] = out[..., 0, 11, 2] = _c29
    out[..., 0, 3, 3] = _c15
    out[..., 0, 3, 9] = out[..., 0, 9, 3] = _c28
    out[..., 0, 3, 10] = out[..., 0, 10, 3] = _c28
    out[..., 0, 4, 4] = _c16
    out[..., 0, 4, 9] = out[..., 0, 9, 4] = _c29
    out[..., 0, 4, 11] = out[..., 0, 11, 4] = _c29
    out[..., 0, 9, 9] = -_c30 - _c31 - _c32
    out[..., 0, 9, 10] = out[..., 0, 10, 9] = _c33
    out[..., 0, 9, 11] = out[..., 0, 11, 9] = _c34
    out[..., 0, 10, 10] = _c33
    out[..., 0, 11, 11] = _c34
    out[..., 1, 2, 2] = _c37 + _c40 + thetadot*(_c27 + _c35 + _c38)
    out[..., 1, 2, 3] = out[..., 1, 3, 2] = _c41
    out[..., 1, 2, 4] = out[..., 1, 4, 2] = _c42
    out[..., 1, 2, 9] = out[..., 1, 9, 2] = -2*_c14*thetadot - _c43 - _c44
    out[..., 1, 2, 10] = out[..., 1, 10, 2] = _c45
    out[..., 1, 2, 11] = out[..., 1, 11, 2] = _c46
    out[..., 1, 3, 3] = _c41
    out[..., 1, 3, 9] = out[..., 1, 9, 3] = _c45
    out[..., 1, 3, 10] = out[..., 1, 10, 3] = _c45
    out[..., 1, 4, 4] = _c42
    out[..., 1, 4, 9] = out[..., 1, 9, 4] = _c46
    out[..., 1, 4, 11] = out[..., 1, 11, 4] = _c46
    out[..., 1, 9, 9] = -_c18 - _c21 - _c47
    out[..., 1, 9, 10] = out[..., 1, 10, 9] = _c48
    out[..., 1, 9, 11] = out[..., 1, 11, 9] = _c49
    out[..., 1, 10, 10] = _c48
    out[..., 1, 11, 11] = _c49
    out[..., 2, 2, 2] = _c55 + _c61 + thetadot*(_c53 + _c59 + _c62*thetadot)
    out[..., 2, 2, 5] = out[..., 2, 5, 2] = _c63
    out[..., 2, 2, 6] = out[..., 2, 6, 2] = _c64
    out[..., 2, 2, 9] = out[..., 2, 9, 2] = _c67 + _c70 + 2*_c73
    out[..., 2, 2, 12] = out[..., 2, 12, 2] = _c74
    out[..., 2, 2, 13] = out[..., 2, 13, 2] = _c75
    out[..., 2, 5, 5] = _c63
    out[..., 2, 5, 9] = out[..., 2, 9, 5] = _c74
    out[..., 2, 5, 12] = out[..., 2, 12, 5] = _c74
    out[..., 2, 6, 6] = _c64
    out[..., 2, 6, 9] = out[..., 2, 9, 6] = _c75
    out[..., 2, 6, 13] = out[..., 2, 13, 6] = _c75
    out[..., 2, 9, 9] = _c30 - _c76 - _c77
    out[..., 2, 9, 12] = out[..., 2, 12, 9] = _c78
    out[..., 2, 9, 13] = out[..., 2, 13, 9] = _c79
    out[..., 2, 12, 12] = _c78
    out[..., 2, 13, 13] = _c79
    out[..., 3, 2, 2] = _c82 + _c85 + thetadot*(_c73 + _c80 + _c83)
    out[..., 3, 2, 5] = out[..., 3, 5, 2] = _c86
    out[..., 3, 2, 6] = out[..., 3, 6, 2] = _c87
    out[..., 3, 2, 9] = out[..., 3, 9, 2] = -2*_c62*thetadot - _c88 - _c89
    out[..., 3, 2, 12] = out[..., 3, 12, 2] = _c90
    out[..., 3, 2, 13] = out[..., 3, 13, 2] = _c91
    out[..., 3, 5, 5] = _c86
    out[..., 3, 5, 9] = out[..., 3, 9, 5] = _c90
    out[..., 3, 5, 12] = out[..., 3, 12, 5] = _c90
    out[..., 3, 6, 6] = _c87
    out[..., 3, 6, 9] = out[..., 3, 9, 6] = _c91
    out[..., 3, 6, 13] = out[..., 3, 13, 6] = _c91
    out[..., 3, 9, 9] = _c47 - _c66 - _c69
    out[..., 3, 9, 12] = out[..., 3, 12, 9] = _c92
    out[..., 3, 9, 13] = out[..., 3, 13, 9] = _c93
    out[..., 3, 12, 12] = _c92
    out[..., 3, 13, 13] = _c93
    return out


def double_stance_Jdqd_point(y, out):
    """contact acceleration bias J̇q̇ of mode double_stance at one point y, into out (4,)."""
    theta = y[2]
    alpha_f = y[3]
    beta_f = y[4]
    alpha_r = y[5]
    beta_r = y[6]
    thetadot = y[9]
    alpha_fdot = y[10]
    beta_fdot = y[11]
    alpha_rdot = y[12]
    beta_rdot = y[13]
    _c0 = alpha_f + theta
    _c1 = 0.15*numpy.cos(_c0)
    _c2 = _c1*alpha_fdot
    _c3 = beta_f + theta
    _c4 = 0.15*numpy.cos(_c3)
    _c5 = _c4*beta_fdot
    _c6 = 0.2*numpy.cos(theta)
    _c7 = 0.15*numpy.sin(_c0)
    _c8 = _c7*alpha_fdot
    _c9 = 0.15*numpy.sin(_c3)
    _c10 = _c9*beta_fdot
    _c11 = 0.2*numpy.sin(theta)
    _c12 = alpha_r + theta
    _c13 = 0.15*numpy.cos(_c12)
    _c14 = _c13*alpha_rdot
    _c15 = beta_r + theta
    _c16 = 0.15*numpy.cos(_c15)
    _c17 = _c16*beta_rdot
    _c18 = 0.15*numpy.sin(_c12)
    _c19 = _c18*alpha_rdot
    _c20 = 0.15*numpy.sin(_c15)
    _c21 = _c20*beta_rdot
    out[0] = alpha_fdot*(-_c1*thetadot - _c2) + beta_fdot*(-_c4*thetadot - _c5) + thetadot*(-_c2 - _c5 + thetadot*(-_c1 - _c4 - _c6))
    out[1] = alpha_fdot*(-_c7*thetadot - _c8) + beta_fdot*(-_c10 - _c9*thetadot) + thetadot*(-_c10 - _c8 + thetadot*(-_c11 - _c7 - _c9))
    out[2] = alpha_rdot*(-_c13*thetadot - _c14) + beta_rdot*(-_c16*thetadot - _c17) + thetadot*(-_c14 - _c17 + thetadot*(-_c13 - _c16 + _c6))
    out[3] = alpha_rdot*(-_c18*thetadot - _c19) + beta_rdot*(-_c20*thetadot - _c21) + thetadot*(-_c19 - _c21 + thetadot*(_c11 - _c18 - _c20))


double_stance_Jdqd_jac_directions = (2, 3, 4, 5, 6, 9, 10, 11, 12, 13)
double_stance_Jdqd_hess_pairs = (48, 49, 50, 51, 52, 55, 56, 57, 58, 59, 71, 72, 78, 79, 94, 96, 101, 103, 117, 120, 124, 127, 140, 144, 147, 151, 209, 210, 211, 212, 213, 216, 217, 218, 219, 220, 232, 233, 239, 240, 255, 257, 262, 264, 278, 281, 285, 288, 301, 305, 308, 312)


def double_stance_Jdqd_hess_compact(y):
    """Second derivatives of contact acceleration bias J̇q̇ of mode double_stance on double_stance_Jdqd_hess_pairs: (..., 4, 52)."""
    y = numpy.asarray(y, dtype=float)
    theta = y[..., 2]
    alpha_f = y[..., 3]
    beta_f = y[..., 4]
    alpha_r = y[..., 5]
    beta_r = y[..., 6]
    thetadot = y[..., 9]
    alpha_fdot = y[..., 10]
    beta_fdot = y[..., 11]
    alpha_rdot = y[..., 12]
    beta_rdot = y[..., 13]
    _c0 = alpha_f + theta
    _c1 = numpy.cos(_c0)
    _c2 = 0.15*_c1
    _c3 = _c2*alpha_fdot
    _c4 = _c2*thetadot + _c3
    _c5 = _c4*alpha_fdot
    _c6 = beta_f + theta
    _c7 = numpy.cos(_c6)
    _c8 = 0.15*_c7
    _c9 = _c8*beta_fdot
    _c10 = _c8*thetadot + _c9
    _c11 = _c10*beta_fdot
    _c12 = numpy.cos(theta)
    _c13 = 0.2*_c12
    _c14 = _c13 + _c2 + _c8
    _c15 = _c4*thetadot + _c5
    _c16 = _c10*thetadot + _c11
    _c17 = numpy.sin(_c0)
    _c18 = 0.3*_c17
    _c19 = _c18*alpha_fdot
    _c20 = numpy.sin(_c6)
    _c21 = 0.3*_c20
    _c22 = _c21*beta_fdot
    _c23 = numpy.sin(theta)
    _c24 = 0.2*_c23
    _c25 = 0.15*_c17
    _c26 = 0.15*_c20
    _c27 = thetadot*(_c24 + _c25 + _c26)
    _c28 = _c18*thetadot + _c19
    _c29 = _c21*thetadot + _c22
    _c30 = 0.4*_c12
    _c31 = 0.3*_c1
    _c32 = 0.3*_c7
    _c33 = -_c31
    _c34 = -_c32
    _c35 = _c25*alpha_fdot
    _c36 = _c25*thetadot + _c35
    _c37 = _c36*alpha_fdot
    _c38 = _c26*beta_fdot
    _c39 = _c26*thetadot + _c38
    _c40 = _c39*beta_fdot
    _c41 = _c36*thetadot + _c37
    _c42 = _c39*thetadot + _c40
    _c43 = _c31*alpha_fdot
    _c44 = _c32*beta_fdot
    _c45 = -_c31*thetadot - _c43
    _c46 = -_c32*thetadot - _c44
    _c47 = 0.4*_c23
    _c48 = -_c18
    _c49 = -_c21
    _c50 = alpha_r + theta
    _c51 = numpy.cos(_c50)
    _c52 = 0.15*_c51
    _c53 = _c52*alpha_rdot
    _c54 = _c52*thetadot + _c53
    _c55 = _c54*alpha_rdot
    _c56 = beta_r + theta
    _c57 = numpy.cos(_c56)
    _c58 = 0.15*_c57
    _c59 = _c58*beta_rdot
    _c60 = _c58*thetadot + _c59
    _c61 = _c60*beta_rdot
    _c62 = -_c13 + _c52 + _c58
    _c63 = _c54*thetadot + _c55
    _c64 = _c60*thetadot + _c61
    _c65 = numpy.sin(_c50)
    _c66 = 0.3*_c65
    _c67 = _c66*alpha_rdot
    _c68 = numpy.sin(_c56)
    _c69 = 0.3*_c68
    _c70 = _c69*beta_rdot
    _c71 = 0.15*_c65
    _c72 = 0.15*_c68
    _c73 = thetadot*(-_c24 + _c71 + _c72)
    _c74 = _c66*thetadot + _c67
    _c75 = _c69*thetadot + _c70
    _c76 = 0.3*_c51
    _c77 = 0.3*_c57
    _c78 = -_c76
    _c79 = -_c77
    _c80 = _c71*alpha_rdot
    _c81 = _c71*thetadot + _c80
    _c82 = _c81*alpha_rdot
    _c83 = _c72*beta_rdot
    _c84 = _c72*thetadot + _c83
    _c85 = _c84*beta_rdot
    _c86 = _c81*thetadot + _c82
    _c87 = _c84*thetadot + _c85
    _c88 = _c76*alpha_rdot
    _c89 = _c77*beta_rdot
    _c90 = -_c76*thetadot - _c88
    _c91 = -_c77*thetadot - _c89
    _c92 = -_c66
    _c93 = -_c69
    out = numpy.zeros(y.shape[:-1] + (4, 52))
    out[..., 0, 0] = _c11 + _c5 + thetadot*(_c14*thetadot + _c3 + _c9)
    out[..., 0, 1] = out[..., 0, 10] = _c15
    out[..., 0, 2] = out[..., 0, 14] = _c16
    out[..., 0, 5] = out[..., 0, 26] = _c19 + _c22 + 2*_c27
    out[..., 0, 6] = out[..., 0, 36] = _c28
    out[..., 0, 7] = out[..., 0, 40] = _c29
    out[..., 0, 11] = _c15
    out[..., 0, 12] = out[..., 0, 27] = _c28
    out[..., 0, 13] = out[..., 0, 37] = _c28
    out[..., 0, 15] = _c16
    out[..., 0, 16] = out[..., 0, 28] = _c29
    out[..., 0, 17] = out[..., 0, 41] = _c29
    out[..., 0, 31] = -_c30 - _c31 - _c32
    out[..., 0, 32] = out[..., 0, 38] = _c33
    out[..., 0, 33] = out[..., 0, 42] = _c34
    out[..., 0, 39] = _c33
    out[..., 0, 43] = _c34
    out[..., 1, 0] = _c37 + _c40 + thetadot*(_c27 + _c35 + _c38)
    out[..., 1, 1] = out[..., 1, 10] = _c41
    out[..., 1, 2] = out[..., 1, 14] = _c42
    out[..., 1, 5] = out[..., 1, 26] = -2*_c14*thetadot - _c43 - _c44
    out[..., 1, 6] = out[..., 1, 36] = _c45
    out[..., 1, 7] = out[..., 1, 40] = _c46
    out[..., 1, 11] = _c41
    out[..., 1, 12] = out[..., 1, 27] = _c45
    out[..., 1, 13] = out[..., 1, 37] = _c45
    out[..., 1, 15] = _c42
    out[..., 1, 16] = out[..., 1, 28] = _c46
    out[..., 1, 17] = out[..., 1, 41] = _c46
    out[..., 1, 31] = -_c18 - _c21 - _c47
    out[..., 1, 32] = out[..., 1, 38] = _c48
    out[..., 1, 33] = out[..., 1, 42] = _c49
    out[..., 1, 39] = _c48
    out[..., 1, 43] = _c49
    out[..., 2, 0] = _c55 + _c61 + thetadot*(_c53 + _c59 + _c62*thetadot)
    out[..., 2, 3] = out[..., 2, 18] = _c63
    out[..., 2, 4] = out[..., 2, 22] = _c64
    out[..., 2, 5] = out[..., 2, 26] = _c67 + _c70 + 2*_c73
    out[..., 2, 8] = out[..., 2, 44] = _c74
    out[..., 2, 9] = out[..., 2, 48] = _c75
    out[..., 2, 19] = _c63
    out[..., 2, 20] = out[..., 2, 29] = _c74
    out[..., 2, 21] = out[..., 2, 45] = _c74
    out[..., 2, 23] = _c64
    out[..., 2, 24] = out[..., 2, 30] = _c75
    out[..., 2, 25] = out[..., 2, 49] = _c75
    out[..., 2, 31] = _c30 - _c76 - _c77
    out[..., 2, 34] = out[..., 2, 46] = _c78
    out[..., 2, 35] = out[..., 2, 50] = _c79
    out[..., 2, 47] = _c78
    out[..., 2, 51] = _c79
    out[..., 3, 0] = _c82 + _c85 + thetadot*(_c73 + _c80 + _c83)
    out[..., 3, 3] = out[..., 3, 18] = _c86
    out[..., 3, 4] = out[..., 3, 22] = _c87
    out[..., 3, 5] = out[..., 3, 26] = -2*_c62*thetadot - _c88 - _c89
    out[..., 3, 8] = out[..., 3, 44] = _c90
    out[..., 3, 9] = out[..., 3, 48] = _c91
    out[..., 3, 19] = _c86
    out[..., 3, 20] = out[..., 3, 29] = _c90
    out[..., 3, 21] = out[..., 3, 45] = _c90
    out[..., 3, 23] = _c87
    out[..., 3, 24] = out[..., 3, 30] = _c91
    out[..., 3, 25] = out[..., 3, 49] = _c91
    out[..., 3, 31] = _c47 - _c66 - _c69
    out[..., 3, 34] = out[..., 3, 46] = _c92
    out[..., 3, 35] = out[..., 3, 50] = _c93
    out[..., 3, 47] = _c92
    out[..., 3, 51] = _c93
    return out


def double_stance_c(y):
    """constraints of mode double_stance: shape (..., 6)."""
    y = numpy.asarray(y, dtype=float)
    front_Fx = y[..., 23]
    front_Fz = y[..., 24]
    rear_Fx = y[..., 25]
    rear_Fz = y[..., 26]
    out = numpy.zeros(y.shape[:-1] + (6,))
    out[..., 0] = front_Fz
    out[..., 1] = front_Fx + 0.5*front_Fz
    out[..., 2] = -front_Fx + 0.5*front_Fz
    out[..., 3] = rear_Fz
    out[..., 4] = rear_Fx + 0.5*rear_Fz
    out[..., 5] = -rear_Fx + 0.5*rear_Fz
    return out


def double_stance_c_jac(y):
    """Jacobian of constraints of mode double_stance in the arguments: (..., 6, 27)."""
    y = numpy.asarray(y, dtype=float)
    out = numpy.zeros(y.shape[:-1] + (6, 27))
    out[..., 0, 24] = 1
    out[..., 1, 23] = 1
    out[..., 1, 24] = 0.5
    out[..., 2, 23] = -1
    out[..., 2, 24] = 0.5
    out[..., 3, 26] = 1
    out[..., 4, 25] = 1
    out[..., 4, 26] = 0.5
    out[..., 5, 25] = -1
    out[..., 5, 26] = 0.5
    return out


def double_stance_c_hess(y):
    """Second derivatives of constraints of mode double_stance: (..., 6, 27, 27)."""
    y = numpy.asarray(y, dtype=float)
    out = numpy.zeros(y.shape[:-1] + (6, 27, 27))
    return out


def double_stance_c_point(y, out):
    """constraints of mode double_stance at one point y, into out (6,)."""
    front_Fx = y[23]
    front_Fz = y[24]
    rear_Fx = y[25]
    rear_Fz = y[26]
    out[0] = front_Fz
    out[1] = front_Fx + 0.5*front_Fz
    out[2] = -front_Fx + 0.5*front_Fz
    out[3] = rear_Fz
    out[4] = rear_Fx + 0.5*rear_Fz
    out[5] = -rear_Fx + 0.5*rear_Fz


double_stance_c_jac_directions = (23, 24, 25, 26)
double_stance_c_hess_pairs = ()


def double_stance_c_hess_compact(y):
    """Second derivatives of constraints of mode double_stance on double_stance_c_hess_pairs: (..., 6, 0)."""
    y = numpy.asarray(y, dtype=float)
    out = numpy.zeros(y.shape[:-1] + (6, 0))
    return out


def flight_to_front_stance_guard(y):
    """guard of flight->front_stance: shape (..., 1)."""
    y = numpy.asarray(y, dtype=float)
    z = y[..., 1]
    theta = y[..., 2]
    alpha_f = y[..., 3]
    beta_f = y[..., 4]
    out = numpy.zeros(y.shape[:-1] + (1,))
    out[..., 0] = z + 0.2*numpy.sin(theta) + 0.15*numpy.sin(alpha_f + theta) + 0.15*numpy.sin(beta_f + theta)
    return out


def flight_to_front_stance_guard_jac(y):
    """Jacobian of guard of flight->front_stance in the arguments: (..., 1, 23)."""
    y = numpy.asarray(y, dtype=float)
    theta = y[..., 2]
    alpha_f = y[..., 3]
    beta_f = y[..., 4]
    _c0 = 0.15*numpy.cos(alpha_f + theta)
    _c1 = 0.15*numpy.cos(beta_f + theta)
    out = numpy.zeros(y.shape[:-1] + (1, 23))
    out[..., 0, 1] = 1
    out[..., 0, 2] = _c0 + _c1 + 0.2*numpy.cos(theta)
    out[..., 0, 3] = _c0
    out[..., 0, 4] = _c1
    return out


def flight_to_front_stance_guard_hess(y):
    """Second derivatives of guard of flight->front_stance: (..., 1, 23, 23)."""
    y = numpy.asarray(y, dtype=float)
    theta = y[..., 2]
    alpha_f = y[..., 3]
    beta_f = y[..., 4]
    _c0 = 0.15*numpy.sin(alpha_f + theta)
    _c1 = 0.15*numpy.sin(beta_f + theta)
    _c2 = -_c0
    _c3 = -_c1
    out = numpy.zeros(y.shape[:-1] + (1, 23, 23))
    out[..., 0, 2, 2] = -_c0 - _c1 - 0.2*numpy.sin(theta)
    out[..., 0, 2, 3] = out[..., 0, 3, 2] = _c2
    out[..., 0, 2, 4] = out[..., 0, 4, 2] = _c3
    out[..., 0, 3, 3] = _c2
    out[..., 0, 4, 4] = _c3
    return out


def flight_to_front_stance_guard_point(y, out):
    """guard of flight->front_stance at one point y, into out (1,)."""
    z = y[1]
    theta = y[2]
    alpha_f = y[3]
    beta_f = y[4]
    out[0] = z + 0.2*numpy.sin(theta) + 0.15*numpy.sin(alpha_f + theta) + 0.15*numpy.sin(beta_f + theta)


flight_to_front_stance_guard_jac_directions = (1, 2, 3, 4)
flight_to_front_stance_guard_hess_pairs = (48, 49, 50, 71, 72, 94, 96)


def flight_to_front_stance_guard_hess_compact(y):
    """Second derivatives of guard of flight->front_stance on flight_to_front_stance_guard_hess_pairs: (..., 1, 7)."""
    y = numpy.asarray(y, dtype=float)
    theta = y[..., 2]
    alpha_f = y[..., 3]
    beta_f = y[..., 4]
    _c0 = 0.15*numpy.sin(alpha_f + theta)
    _c1 = 0.15*numpy.sin(beta_f + theta)
    _c2 = -_c0
    _c3 = -_c1
    out = numpy.zeros(y.shape[:-1] + (1, 7))
    out[..., 0, 0] = -_c0 - _c1 - 0.2*numpy.sin(theta)
    out[..., 0, 1] = out[..., 0, 3] = _c2
    out[..., 0, 2] = out[..., 0, 5] = _c3
    out[..., 0, 4] = _c2
    out[..., 0, 6] = _c3
    return out


def flight_to_front_stance_c(y):
    """impact constraints of flight->front_stance: shape (..., 3)."""
    y = numpy.asarray(y, dtype=float)
    front_Lx = y[..., 23]
    front_Lz = y[..., 24]
    out = numpy.zeros(y.shape[:-1] + (3,))
    out[..., 0] = front_Lz
    out[..., 1] = front_Lx + 0.5*front_Lz
    out[..., 2] = -front_Lx + 0.5*front_Lz
    return out


def flight_to_front_stance_c_jac(y):
    """Jacobian of impact constraints of flight->front_stance in the arguments: (..., 3, 25)."""
    y = numpy.asarray(y, dtype=float)
    out = numpy.zeros(y.shape[:-1] + (3, 25))
    out[..., 0, 24] = 1
    out[..., 1, 23] = 1
    out[..., 1, 24] = 0.5
    out[..., 2, 23] = -1
    out[..., 2, 24] = 0.5
    return out


def flight_to_front_stance_c_hess(y):
    """Second derivatives of impact constraints of flight->front_stance: (..., 3, 25, 25)."""
    y = numpy.asarray(y, dtype=float)
    out = numpy.zeros(y.shape[:-1] + (3, 25, 25))
    return out


def flight_to_front_stance_c_point(y, out):
    """impact constraints of flight->front_stance at one point y, into out (3,)."""
    front_Lx = y[23]
    front_Lz = y[24]
    out[0] = front_Lz
    out[1] = front_Lx + 0.5*front_Lz
    out[2] = -front_Lx + 0.5*front_Lz


flight_to_front_stance_c_jac_directions = (23, 24)
flight_to_front_stance_c_hess_pairs = ()


def flight_to_front_stance_c_hess_compact(y):
    """Second derivatives of impact constraints of flight->front_stance on flight_to_front_stance_c_hess_pairs: (..., 3, 0)."""
    y = numpy.asarray(y, dtype=float)
    out = numpy.zeros(y.shape[:-1] + (3, 0))
    return out


def front_stance_to_double_stance_guard(y):
    """guard of front_stance->double_stance: shape (..., 1)."""
    y = numpy.asarray(y, dtype=float)
    z = y[..., 1]
    theta = y[..., 2]
    alpha_r = y[..., 5]
    beta_r = y[..., 6]
    out = numpy.zeros(y.shape[:-1] + (1,))
    out[..., 0] = z - 0.2*numpy.sin(theta) + 0.15*numpy.sin(alpha_r + theta) + 0.15*numpy.sin(beta_r + theta)
    return out


def front_stance_to_double_stance_guard_jac(y):
    """Jacobian of guard of front_stance->double_stance in the arguments: (..., 1, 23)."""
    y = numpy.asarray(y, dtype=float)
    theta = y[..., 2]
    alpha_r = y[..., 5]
    beta_r = y[..., 6]
    _c0 = 0.15*numpy.cos(alpha_r + theta)
    _c1 = 0.15*numpy.cos(beta_r + theta)
    out = numpy.zeros(y.shape[:-1] + (1, 23))
    out[..., 0, 1] = 1
    out[..., 0, 2] = _c0 + _c1 - 0.2*numpy.cos(theta)
    out[..., 0, 5] = _c0
    out[..., 0, 6] = _c1
    return out


def front_stance_to_double_stance_guard_hess(y):
    """Second derivatives of guard of front_stance->double_stance: (..., 1, 23, 23)."""
    y = numpy.asarray(y, dtype=float)
    theta = y[..., 2]
    alpha_r = y[..., 5]
    beta_r = y[..., 6]
    _c0 = 0.15*numpy.sin(alpha_r + theta)
    _c1 = 0.15*numpy.sin(beta_r + theta)
    _c2 = -_c0
    _c3 = -_c1
    out = numpy.zeros(y.shape[:-1] + (1, 23, 23))
    out[..., 0, 2, 2] = -_c0 - _c1 + 0.2*numpy.sin(theta)
    out[..., 0, 2, 5] = out[..., 0, 5, 2] = _c2
    out[..., 0, 2, 6] = out[..., 0, 6, 2] = _c3
    out[..., 0, 5, 5] = _c2
    out[..., 0, 6, 6] = _c3
    return out


def front_stance_to_double_stance_guard_point(y, out):
    """guard of front_stance->double_stance at one point y, into out (1,)."""
    z = y[1]
    theta = y[2]
    alpha_r = y[5]
    beta_r = y[6]
    out[0] = z - 0.2*numpy.sin(theta) + 0.15*numpy.sin(alpha_r + theta) + 0.15*numpy.sin(beta_r + theta)


front_stance_to_double_stance_guard_jac_directions = (1, 2, 5, 6)
front_stance_to_double_stance_guard_hess_pairs = (48, 51, 52, 117, 120, 140, 144)


def front_stance_to_double_stance_guard_hess_compact(y):
    """Second derivatives of guard of front_stance->double_stance on front_stance_to_double_stance_guard_hess_pairs: (..., 1, 7)."""
    y = numpy.asarray(y, dtype=float)
    theta = y[..., 2]
    alpha_r = y[..., 5]
    beta_r = y[..., 6]
    _c0 = 0.15*numpy.sin(alpha_r + theta)
    _c1 = 0.15*numpy.sin(beta_r + theta)
    _c2 = -_c0
    _c3 = -_c1
    out = numpy.zeros(y.shape[:-1] + (1, 7))
    out[..., 0, 0] = -_c0 - _c1 + 0.2*numpy.sin(theta)
    out[..., 0, 1] = out[..., 0, 3] = _c2
    out[..., 0, 2] = out[..., 0, 5] = _c3
    out[..., 0, 4] = _c2
    out[..., 0, 6] = _c3
    return out


def front_stance_to_double_stance_c(y):
    """impact constraints of front_stance->double_stance: shape (..., 6)."""
    y = numpy.asarray(y, dtype=float)
    front_Lx = y[..., 23]
    front_Lz = y[..., 24]
    rear_Lx = y[..., 25]
    rear_Lz = y[..., 26]
    out = numpy.zeros(y.shape[:-1] + (6,))
    out[..., 0] = front_Lz
    out[..., 1] = front_Lx + 0.5*front_Lz
    out[..., 2] = -front_Lx + 0.5*front_Lz
    out[..., 3] = rear_Lz
    out[..., 4] = rear_Lx + 0.5*rear_Lz
    out[..., 5] = -rear_Lx + 0.5*rear_Lz
    return out


def front_stance_to_double_stance_c_jac(y):
    """Jacobian of impact constraints of front_stance->double_stance in the arguments: (..., 6, 27)."""
    y = numpy.asarray(y, dtype=float)
    out = numpy.zeros(y.shape[:-1] + (6, 27))
    out[..., 0, 24] = 1
    out[..., 1, 23] = 1
    out[..., 1, 24] = 0.5
    out[..., 2, 23] = -1
    out[..., 2, 24] = 0.5
    out[..., 3, 26] = 1
    out[..., 4, 25] = 1
    out[..., 4, 26] = 0.5
    out[..., 5, 25] = -1
    out[..., 5, 26] = 0.5
    return out


def front_stance_to_double_stance_c_hess(y):
    """Second derivatives of impact constraints of front_stance->double_stance: (..., 6, 27, 27)."""
    y = numpy.asarray(y, dtype=float)
    out = numpy.zeros(y.shape[:-1] + (6, 27, 27))
    return out


def front_stance_to_double_stance_c_point(y, out):
    """impact constraints of front_stance->double_stance at one point y, into out (6,)."""
    front_Lx = y[23]
    front_Lz = y[24]
    rear_Lx = y[25]
    rear_Lz = y[26]
    out[0] = front_Lz
    out[1] = front_Lx + 0.5*front_Lz
    out[2] = -front_Lx + 0.5*front_Lz
    out[3] = rear_Lz
    out[4] = rear_Lx + 0.5*rear_Lz
    out[5] = -rear_Lx + 0.5*rear_Lz


front_stance_to_double_stance_c_jac_directions = (23, 24, 25, 26)
front_stance_to_double_stance_c_hess_pairs = ()


def front_stance_to_double_stance_c_hess_compact(y):
    """Second derivatives of impact constraints of front_stance->double_stance on front_stance_to_double_stance_c_hess_pairs: (..., 6, 0)."""
    y = numpy.asarray(y, dtype=float)
    out = numpy.zeros(y.shape[:-1] + (6, 0))
    return out


def flight_dynamics_point(y, out):
    """Accelerations q̈ and contact forces λ of mode flight at one point y, into out (8,):
    (q̈, λ, 1.0), or 0.0 last where a pivot of the unpivoted LDLᵀ solve failed its check."""
    alpha_f = y[3]
    beta_f = y[4]
    alpha_r = y[5]
    beta_r = y[6]
    alpha_fdot = y[10]
    beta_fdot = y[11]
    alpha_rdot = y[12]
    beta_rdot = y[13]
    tau_alpha_f = y[14]
    tau_beta_f = y[15]
    tau_alpha_r = y[16]
    tau_beta_r = y[17]
    m = y[18]
    I = y[19]
    k = y[20]
    b = y[21]
    _s0 = I + 0.02
    _s1 = -9.81*m
    _s2 = -alpha_fdot*b - k*(alpha_f + 2.356194490192345) + tau_alpha_f
    _s3 = -b*beta_fdot - k*(beta_f + 0.7853981633974483) + tau_beta_f
    _s4 = -alpha_rdot*b - k*(alpha_r + 2.356194490192345) + tau_alpha_r
    _s5 = -b*beta_rdot - k*(beta_r + 0.7853981633974483) + tau_beta_r
    _s6 = 1.0 / m
    _s7 = 1.0 / m
    _s8 = 1.0 / 0.005
    _s9 = 0.005 * _s8
    _s10 = _s0 - (_s9 * 0.005)
    _s11 = 1.0 / 0.005
    _s12 = 0.005 * _s11
    _s13 = _s10 - (_s12 * 0.005)
    _s14 = 1.0 / 0.005
    _s15 = 0.005 * _s14
    _s16 = _s13 - (_s15 * 0.005)
    _s17 = 1.0 / _s16
    _s18 = 0.005 * _s17
    _s19 = 0.005 - (_s18 * 0.005)
    _s20 = 1.0 / _s19
    _s21 = -(_s9 * _s2 + _s12 * _s3 + _s15 * _s4)
    _s22 = _s5 - (_s18 * _s21)
    _s23 = _s1 * _s7
    _s24 = _s2 * _s8
    _s25 = _s3 * _s11
    _s26 = _s4 * _s14
    _s27 = _s21 * _s17
    _s28 = _s22 * _s20
    _s29 = _s27 - (_s18 * _s28)
    _s30 = _s26 - (_s15 * _s29)
    _s31 = _s25 - (_s12 * _s29)
    _s32 = _s24 - (_s9 * _s29)
    out[0] = 0.0
    out[1] = _s23
    out[3] = _s32
    out[4] = _s31
    out[5] = _s30
    out[2] = _s29
    out[6] = _s28
    out[7] = 1.0 if m > 0.0 and m > 0.0 and _s16 > 1e-12 * _s0 and _s19 > 1e-12 * 0.005 else 0.0


def front_stance_dynamics_point(y, out):
    """Accelerations q̈ and contact forces λ of mode front_stance at one point y, into out (10,):
    (q̈, λ, 1.0), or 0.0 last where a pivot of the unpivoted LDLᵀ solve failed its check."""
    theta = y[2]
    alpha_f = y[3]
    beta_f = y[4]
    alpha_r = y[5]
    beta_r = y[6]
    thetadot = y[9]
    alpha_fdot = y[10]
    beta_fdot = y[11]
    alpha_rdot = y[12]
    beta_rdot = y[13]
    tau_alpha_f = y[14]
    tau_beta_f = y[15]
    tau_alpha_r = y[16]
    tau_beta_r = y[17]
    m = y[18]
    I = y[19]
    k = y[20]
    b = y[21]
    _c0 = alpha_f + theta
    _c1 = 0.15*numpy.sin(_c0)
    _c2 = beta_f + theta
    _c3 = 0.15*numpy.sin(_c2)
    _c4 = -_c1 - _c3 - 0.2*numpy.sin(theta)
    _c5 = 0.15*numpy.cos(_c0)
    _c6 = _c5*alpha_fdot
    _c7 = 0.15*numpy.cos(_c2)
    _c8 = _c7*beta_fdot
    _c9 = _c5 + _c7 + 0.2*numpy.cos(theta)
    _c10 = _c1*alpha_fdot
    _c11 = _c3*beta_fdot
    _s0 = I + 0.02
    _s1 = -9.81*m
    _s2 = -alpha_fdot*b - k*(alpha_f + 2.356194490192345) + tau_alpha_f
    _s3 = -b*beta_fdot - k*(beta_f + 0.7853981633974483) + tau_beta_f
    _s4 = -alpha_rdot*b - k*(alpha_r + 2.356194490192345) + tau_alpha_r
    _s5 = -b*beta_rdot - k*(beta_r + 0.7853981633974483) + tau_beta_r
    _s6 = -_c1
    _s7 = -_c3
    _s8 = alpha_fdot*(-_c5*thetadot - _c6) + beta_fdot*(-_c7*thetadot - _c8) + thetadot*(-_c6 - _c8 - _c9*thetadot)
    _s9 = alpha_fdot*(-_c1*thetadot - _c10) + beta_fdot*(-_c11 - _c3*thetadot) + thetadot*(-_c10 - _c11 + _c4*thetadot)
    _s10 = 1.0 / m
    _s11 = 1.0 / m
    _s12 = 1.0 / 0.005
    _s13 = 0.005 * _s12
    _s14 = _s0 - (_s13 * 0.005)
    _s15 = 1.0 / 0.005
    _s16 = 0.005 * _s15
    _s17 = _s14 - (_s16 * 0.005)
    _s18 = 1.0 / 0.005
    _s19 = 0.005 * _s18
    _s20 = _s17 - (_s19 * 0.005)
    _s21 = 1.0 / _s20
    _s22 = 0.005 * _s21
    _s23 = 0.005 - (_s22 * 0.005)
    _s24 = 1.0 / _s23
    _s25 = -(_s13 * _s2 + _s16 * _s3 + _s19 * _s4)
    _s26 = _s5 - (_s22 * _s25)
    _s27 = _s1 * _s11
    _s28 = _s2 * _s12
    _s29 = _s3 * _s15
    _s30 = _s4 * _s18
    _s31 = _s25 * _s21
    _s32 = _s26 * _s24
    _s33 = _c4 - (_s13 * _s6 + _s16 * _s7)
    _s34 = -(_s22 * _s33)
    _s35 = _c9 - (_s13 * _c5 + _s16 * _c7)
    _s36 = -(_s22 * _s35)
    _s37 = _s10
    _s38 = _s6 * _s12
    _s39 = _s7 * _s15
    _s40 = _s33 * _s21
    _s41 = _s34 * _s24
    _s42 = _s11
    _s43 = _c5 * _s12
    _s44 = _c7 * _s15
    _s45 = _s35 * _s21
    _s46 = _s36 * _s24
    _s47 = _s37 + _s6 * _s38 + _s7 * _s39 + _s33 * _s40 + _s34 * _s41
    _s48 = _c5 * _s38 + _c7 * _s39 + _s35 * _s40 + _s36 * _s41
    _s49 = _s42 + _c5 * _s43 + _c7 * _s44 + _s35 * _s45 + _s36 * _s46
    _s50 = _s6 * _s28 + _s7 * _s29 + _s33 * _s31 + _s34 * _s32
    _s51 = -(_s8 + _s50)
    _s52 = _s27 + _c5 * _s28 + _c7 * _s29 + _s35 * _s31 + _s36 * _s32
    _s53 = -(_s9 + _s52)
    _s54 = 1.0 / _s47
    _s55 = _s48 * _s54
    _s56 = _s49 - (_s55 * _s48)
    _s57 = 1.0 / _s56
    _s58 = _s53 - (_s55 * _s51)
    _s59 = _s51 * _s54
    _s60 = _s58 * _s57
    _s61 = _s59 - (_s55 * _s60)
    _s62 = _s37 * _s61
    _s63 = _s27 + _s42 * _s60
    _s64 = _s28 + _s38 * _s61 + _s43 * _s60
    _s65 = _s29 + _s39 * _s61 + _s44 * _s60
    _s66 = _s31 + _s40 * _s61 + _s45 * _s60
    _s67 = _s32 + _s41 * _s61 + _s46 * _s60
    _s68 = _s66 - (_s22 * _s67)
    _s69 = _s30 - (_s19 * _s68)
    _s70 = _s65 - (_s16 * _s68)
    _s71 = _s64 - (_s13 * _s68)
    out[0] = _s62
    out[1] = _s63
    out[3] = _s71
    out[4] = _s70
    out[5] = _s69
    out[2] = _s68
    out[6] = _s67
    out[7] = _s61
    out[8] = _s60
    out[9] = 1.0 if m > 0.0 and m > 0.0 and _s20 > 1e-12 * _s0 and _s23 > 1e-12 * 0.005 and _s47 > 0.0 and _s56 > 1e-12 * _s49 else 0.0


def front_stance_forces_point(y, out):
    """Contact forces λ of mode front_stance at one point y, into out (10,):
    (·, λ, 1.0) — q̈'s entries left as they were —, or 0.0 last where a pivot of the unpivoted LDLᵀ solve failed its check."""
    theta = y[2]
    alpha_f = y[3]
    beta_f = y[4]
    alpha_r = y[5]
    beta_r = y[6]
    thetadot = y[9]
    alpha_fdot = y[10]
    beta_fdot = y[11]
    alpha_rdot = y[12]
    beta_rdot = y[13]
    tau_alpha_f = y[14]
    tau_beta_f = y[15]
    tau_alpha_r = y[16]
    tau_beta_r = y[17]
    m = y[18]
    I = y[19]
    k = y[20]
    b = y[21]
    _c0 = alpha_f + theta
    _c1 = 0.15*numpy.sin(_c0)
    _c2 = beta_f + theta
    _c3 = 0.15*numpy.sin(_c2)
    _c4 = -_c1 - _c3 - 0.2*numpy.sin(theta)
    _c5 = 0.15*numpy.cos(_c0)
    _c6 = _c5*alpha_fdot
    _c7 = 0.15*numpy.cos(_c2)
    _c8 = _c7*beta_fdot
    _c9 = _c5 + _c7 + 0.2*numpy.cos(theta)
    _c10 = _c1*alpha_fdot
    _c11 = _c3*beta_fdot
    _s0 = I + 0.02
    _s1 = -9.81*m
    _s2 = -alpha_fdot*b - k*(alpha_f + 2.356194490192345) + tau_alpha_f
    _s3 = -b*beta_fdot - k*(beta_f + 0.7853981633974483) + tau_beta_f
    _s4 = -alpha_rdot*b - k*(alpha_r + 2.356194490192345) + tau_alpha_r
    _s5 = -b*beta_rdot - k*(beta_r + 0.7853981633974483) + tau_beta_r
    _s6 = -_c1
    _s7 = -_c3
    _s8 = alpha_fdot*(-_c5*thetadot - _c6) + beta_fdot*(-_c7*thetadot - _c8) + thetadot*(-_c6 - _c8 - _c9*thetadot)
    _s9 = alpha_fdot*(-_c1*thetadot - _c10) + beta_fdot*(-_c11 - _c3*thetadot) + thetadot*(-_c10 - _c11 + _c4*thetadot)
    _s10 = 1.0 / m
    _s11 = 1.0 / m
    _s12 = 1.0 / 0.005
    _s13 = 0.005 * _s12
    _s14 = _s0 - (_s13 * 0.005)
    _s15 = 1.0 / 0.005
    _s16 = 0.005 * _s15
    _s17 = _s14 - (_s16 * 0.005)
    _s18 = 1.0 / 0.005
    _s19 = 0.005 * _s18
    _s20 = _s17 - (_s19 * 0.005)
    _s21 = 1.0 / _s20
    _s22 = 0.005 * _s21
    _s23 = 0.005 - (_s22 * 0.005)
    _s24 = 1.0 / _s23
    _s25 = -(_s13 * _s2 + _s16 * _s3 + _s19 * _s4)
    _s26 = _s5 - (_s22 * _s25)
    _s27 = _s1 * _s11
    _s28 = _s2 * _s12
    _s29 = _s3 * _s15
    _s30 = _s4 * _s18
    _s31 = _s25 * _s21
    _s32 = _s26 * _s24
    _s33 = _c4 - (_s13 * _s6 + _s16 * _s7)
    _s34 = -(_s22 * _s33)
    _s35 = _c9 - (_s13 * _c5 + _s16 * _c7)
    _s36 = -(_s22 * _s35)
    _s37 = _s10
    _s38 = _s6 * _s12
    _s39 = _s7 * _s15
    _s40 = _s33 * _s21
    _s41 = _s34 * _s24
    _s42 = _s11
    _s43 = _c5 * _s12
    _s44 = _c7 * _s15
    _s45 = _s35 * _s21
    _s46 = _s36 * _s24
    _s47 = _s37 + _s6 * _s38 + _s7 * _s39 + _s33 * _s40 + _s34 * _s41
    _s48 = _c5 * _s38 + _c7 * _s39 + _s35 * _s40 + _s36 * _s41
    _s49 = _s42 + _c5 * _s43 + _c7 * _s44 + _s35 * _s45 + _s36 * _s46
    _s50 = _s6 * _s28 + _s7 * _s29 + _s33 * _s31 + _s34 * _s32
    _s51 = -(_s8 + _s50)
    _s52 = _s27 + _c5 * _s28 + _c7 * _s29 + _s35 * _s31 + _s36 * _s32
    _s53 = -(_s9 + _s52)
    _s54 = 1.0 / _s47
    _s55 = _s48 * _s54
    _s56 = _s49 - (_s55 * _s48)
    _s57 = 1.0 / _s56
    _s58 = _s53 - (_s55 * _s51)
    _s59 = _s51 * _s54
    _s60 = _s58 * _s57
    _s61 = _s59 - (_s55 * _s60)
    out[7] = _s61
    out[8] = _s60
    out[9] = 1.0 if m > 0.0 and m > 0.0 and _s20 > 1e-12 * _s0 and _s23 > 1e-12 * 0.005 and _s47 > 0.0 and _s56 > 1e-12 * _s49 else 0.0


def double_stance_dynamics_point(y, out):
    """Accelerations q̈ and contact forces λ of mode double_stance at one point y, into out (12,):
    (q̈, λ, 1.0), or 0.0 last where a pivot of the unpivoted LDLᵀ solve failed its check."""
    theta = y[2]
    alpha_f = y[3]
    beta_f = y[4]
    alpha_r = y[5]
    beta_r = y[6]
    thetadot = y[9]
    alpha_fdot = y[10]
    beta_fdot = y[11]
    alpha_rdot = y[12]
    beta_rdot = y[13]
    tau_alpha_f = y[14]
    tau_beta_f = y[15]
    tau_alpha_r = y[16]
    tau_beta_r = y[17]
    m = y[18]
    I = y[19]
    k = y[20]
    b = y[21]
    _c0 = alpha_f + theta
    _c1 = 0.15*numpy.sin(_c0)
    _c2 = beta_f + theta
    _c3 = 0.15*numpy.sin(_c2)
    _c4 = 0.2*numpy.sin(theta)
    _c5 = -_c1 - _c3 - _c4
    _c6 = 0.15*numpy.cos(_c0)
    _c7 = _c6*alpha_fdot
    _c8 = 0.15*numpy.cos(_c2)
    _c9 = _c8*beta_fdot
    _c10 = 0.2*numpy.cos(theta)
    _c11 = _c10 + _c6 + _c8
    _c12 = _c1*alpha_fdot
    _c13 = _c3*beta_fdot
    _c14 = alpha_r + theta
    _c15 = 0.15*numpy.sin(_c14)
    _c16 = beta_r + theta
    _c17 = 0.15*numpy.sin(_c16)
    _c18 = -_c15 - _c17 + _c4
    _c19 = 0.15*numpy.cos(_c14)
    _c20 = _c19*alpha_rdot
    _c21 = 0.15*numpy.cos(_c16)
    _c22 = _c21*beta_rdot
    _c23 = -_c10 + _c19 + _c21
    _c24 = _c15*alpha_rdot
    _c25 = _c17*beta_rdot
    _s0 = I + 0.02
    _s1 = -9.81*m
    _s2 = -alpha_fdot*b - k*(alpha_f + 2.356194490192345) + tau_alpha_f
    _s3 = -b*beta_fdot - k*(beta_f + 0.7853981633974483) + tau_beta_f
    _s4 = -alpha_rdot*b - k*(alpha_r + 2.356194490192345) + tau_alpha_r
    _s5 = -b*beta_rdot - k*(beta_r + 0.7853981633974483) + tau_beta_r
    _s6 = -_c1
    _s7 = -_c3
    _s8 = alpha_fdot*(-_c6*thetadot - _c7) + beta_fdot*(-_c8*thetadot - _c9) + thetadot*(-_c11*thetadot - _c7 - _c9)
    _s9 = alpha_fdot*(-_c1*thetadot - _c12) + beta_fdot*(-_c13 - _c3*thetadot) + thetadot*(-_c12 - _c13 + _c5*thetadot)
    _s10 = -_c15
    _s11 = -_c17
    _s12 = alpha_rdot*(-_c19*thetadot - _c20) + beta_rdot*(-_c21*thetadot - _c22) + thetadot*(-_c20 - _c22 - _c23*thetadot)
    _s13 = alpha_rdot*(-_c15*thetadot - _c24) + beta_rdot*(-_c17*thetadot - _c25) + thetadot*(_c18*thetadot - _c24 - _c25)
    _s14 = 1.0 / m
    _s15 = 1.0 / m
    _s16 = 1.0 / 0.005
    _s17 = 0.005 * _s16
    _s18 = _s0 - (_s17 * 0.005)
    _s19 = 1.0 / 0.005
    _s20 = 0.005 * _s19
    _s21 = _s18 - (_s20 * 0.005)
    _s22 = 1.0 / 0.005
    _s23 = 0.005 * _s22
    _s24 = _s21 - (_s23 * 0.005)
    _s25 = 1.0 / _s24
    _s26 = 0.005 * _s25
    _s27 = 0.005 - (_s26 * 0.005)
    _s28 = 1.0 / _s27
    _s29 = -(_s17 * _s2 + _s20 * _s3 + _s23 * _s4)
    _s30 = _s5 - (_s26 * _s29)
    _s31 = _s1 * _s15
    _s32 = _s2 * _s16
    _s33 = _s3 * _s19
    _s34 = _s4 * _s22
    _s35 = _s29 * _s25
    _s36 = _s30 * _s28
    _s37 = _c5 - (_s17 * _s6 + _s20 * _s7)
    _s38 = -(_s26 * _s37)
    _s39 = _c11 - (_s17 * _c6 + _s20 * _c8)
    _s40 = -(_s26 * _s39)
    _s41 = _c18 - (_s23 * _s10)
    _s42 = _s11 - (_s26 * _s41)
    _s43 = _c23 - (_s23 * _c19)
    _s44 = _c21 - (_s26 * _s43)
    _s45 = _s14
    _s46 = _s6 * _s16
    _s47 = _s7 * _s19
    _s48 = _s37 * _s25
    _s49 = _s38 * _s28
    _s50 = _s15
    _s51 = _c6 * _s16
    _s52 = _c8 * _s19
    _s53 = _s39 * _s25
    _s54 = _s40 * _s28
    _s55 = _s14
    _s56 = _s10 * _s22
    _s57 = _s41 * _s25
    _s58 = _s42 * _s28
    _s59 = _s15
    _s60 = _c19 * _s22
    _s61 = _s43 * _s25
    _s62 = _s44 * _s28
    _s63 = _s45 + _s6 * _s46 + _s7 * _s47 + _s37 * _s48 + _s38 * _s49
    _s64 = _c6 * _s46 + _c8 * _s47 + _s39 * _s48 + _s40 * _s49
    _s65 = _s50 + _c6 * _s51 + _c8 * _s52 + _s39 * _s53 + _s40 * _s54
    _s66 = _s45 + _s41 * _s48 + _s42 * _s49
    _s67 = _s41 * _s53 + _s42 * _s54
    _s68 = _s55 + _s10 * _s56 + _s41 * _s57 + _s42 * _s58
    _s69 = _s43 * _s48 + _s44 * _s49
    _s70 = _s50 + _s43 * _s53 + _s44 * _s54
    _s71 = _c19 * _s56 + _s43 * _s57 + _s44 * _s58
    _s72 = _s59 + _c19 * _s60 + _s43 * _s61 + _s44 * _s62
    _s73 = _s6 * _s32 + _s7 * _s33 + _s37 * _s35 + _s38 * _s36
    _s74 = -(_s8 + _s73)
    _s75 = _s31 + _c6 * _s32 + _c8 * _s33 + _s39 * _s35 + _s40 * _s36
    _s76 = -(_s9 + _s75)
    _s77 = _s10 * _s34 + _s41 * _s35 + _s42 * _s36
    _s78 = -(_s12 + _s77)
    _s79 = _s31 + _c19 * _s34 + _s43 * _s35 + _s44 * _s36
    _s80 = -(_s13 + _s79)
    _s81 = 1.0 / _s63
    _s82 = _s64 * _s81
    _s83 = _s66 * _s81
    _s84 = _s69 * _s81
    _s85 = _s65 - (_s82 * _s64)
    _s86 = _s67 - (_s83 * _s64)
    _s87 = _s68 - (_s83 * _s66)
    _s88 = _s70 - (_s84 * _s64)
    _s89 = _s71 - (_s84 * _s66)
    _s90 = _s72 - (_s84 * _s69)
    _s91 = 1.0 / _s85
    _s92 = _s86 * _s91
    _s93 = _s88 * _s91
    _s94 = _s87 - (_s92 * _s86)
    _s95 = _s89 - (_s93 * _s86)
    _s96 = _s90 - (_s93 * _s88)
    _s97 = 1.0 / _s94
    _s98 = _s95 * _s97
    _s99 = _s96 - (_s98 * _s95)
    _s100 = 1.0 / _s99
    _s101 = _s76 - (_s82 * _s74)
    _s102 = _s78 - (_s83 * _s74 + _s92 * _s101)
    _s103 = _s80 - (_s84 * _s74 + _s93 * _s101 + _s98 * _s102)
    _s104 = _s74 * _s81
    _s105 = _s101 * _s91
    _s106 = _s102 * _s97
    _s107 = _s103 * _s100
    _s108 = _s106 - (_s98 * _s107)
    _s109 = _s105 - (_s92 * _s108 + _s93 * _s107)
    _s110 = _s104 - (_s82 * _s109 + _s83 * _s108 + _s84 * _s107)
    _s111 = _s45 * _s110 + _s55 * _s108
    _s112 = _s31 + _s50 * _s109 + _s59 * _s107
    _s113 = _s32 + _s46 * _s110 + _s51 * _s109
    _s114 = _s33 + _s47 * _s110 + _s52 * _s109
    _s115 = _s34 + _s56 * _s108 + _s60 * _s107
    _s116 = _s35 + _s48 * _s110 + _s53 * _s109 + _s57 * _s108 + _s61 * _s107
    _s117 = _s36 + _s49 * _s110 + _s54 * _s109 + _s58 * _s108 + _s62 * _s107
    _s118 = _s116 - (_s26 * _s117)
    _s119 = _s115 - (_s23 * _s118)
    _s120 = _s114 - (_s20 * _s118)
    _s121 = _s113 - (_s17 * _s118)
    out[0] = _s111
    out[1] = _s112
    out[3] = _s121
    out[4] = _s120
    out[5] = _s119
    out[2] = _s118
    out[6] = _s117
    out[7] = _s110
    out[8] = _s109
    out[9] = _s108
    out[10] = _s107
    out[11] = 1.0 if m > 0.0 and m > 0.0 and _s24 > 1e-12 * _s0 and _s27 > 1e-12 * 0.005 and _s63 > 0.0 and _s85 > 1e-12 * _s65 and _s94 > 1e-12 * _s68 and _s99 > 1e-12 * _s72 else 0.0


def double_stance_forces_point(y, out):
    """Contact forces λ of mode double_stance at one point y, into out (12,):
    (·, λ, 1.0) — q̈'s entries left as they were —, or 0.0 last where a pivot of the unpivoted LDLᵀ solve failed its check."""
    theta = y[2]
    alpha_f = y[3]
    beta_f = y[4]
    alpha_r = y[5]
    beta_r = y[6]
    thetadot = y[9]
    alpha_fdot = y[10]
    beta_fdot = y[11]
    alpha_rdot = y[12]
    beta_rdot = y[13]
    tau_alpha_f = y[14]
    tau_beta_f = y[15]
    tau_alpha_r = y[16]
    tau_beta_r = y[17]
    m = y[18]
    I = y[19]
    k = y[20]
    b = y[21]
    _c0 = alpha_f + theta
    _c1 = 0.15*numpy.sin(_c0)
    _c2 = beta_f + theta
    _c3 = 0.15*numpy.sin(_c2)
    _c4 = 0.2*numpy.sin(theta)
    _c5 = -_c1 - _c3 - _c4
    _c6 = 0.15*numpy.cos(_c0)
    _c7 = _c6*alpha_fdot
    _c8 = 0.15*numpy.cos(_c2)
    _c9 = _c8*beta_fdot
    _c10 = 0.2*numpy.cos(theta)
    _c11 = _c10 + _c6 + _c8
    _c12 = _c1*alpha_fdot
    _c13 = _c3*beta_fdot
    _c14 = alpha_r + theta
    _c15 = 0.15*numpy.sin(_c14)
    _c16 = beta_r + theta
    _c17 = 0.15*numpy.sin(_c16)
    _c18 = -_c15 - _c17 + _c4
    _c19 = 0.15*numpy.cos(_c14)
    _c20 = _c19*alpha_rdot
    _c21 = 0.15*numpy.cos(_c16)
    _c22 = _c21*beta_rdot
    _c23 = -_c10 + _c19 + _c21
    _c24 = _c15*alpha_rdot
    _c25 = _c17*beta_rdot
    _s0 = I + 0.02
    _s1 = -9.81*m
    _s2 = -alpha_fdot*b - k*(alpha_f + 2.356194490192345) + tau_alpha_f
    _s3 = -b*beta_fdot - k*(beta_f + 0.7853981633974483) + tau_beta_f
    _s4 = -alpha_rdot*b - k*(alpha_r + 2.356194490192345) + tau_alpha_r
    _s5 = -b*beta_rdot - k*(beta_r + 0.7853981633974483) + tau_beta_r
    _s6 = -_c1
    _s7 = -_c3
    _s8 = alpha_fdot*(-_c6*thetadot - _c7) + beta_fdot*(-_c8*thetadot - _c9) + thetadot*(-_c11*thetadot - _c7 - _c9)
    _s9 = alpha_fdot*(-_c1*thetadot - _c12) + beta_fdot*(-_c13 - _c3*thetadot) + thetadot*(-_c12 - _c13 + _c5*thetadot)
    _s10 = -_c15
    _s11 = -_c17
    _s12 = alpha_rdot*(-_c19*thetadot - _c20) + beta_rdot*(-_c21*thetadot - _c22) + thetadot*(-_c20 - _c22 - _c23*thetadot)
    _s13 = alpha_rdot*(-_c15*thetadot - _c24) + beta_rdot*(-_c17*thetadot - _c25) + thetadot*(_c18*thetadot - _c24 - _c25)
    _s14 = 1.0 / m
    _s15 = 1.0 / m
    _s16 = 1.0 / 0.005
    _s17 = 0.005 * _s16
    _s18 = _s0 - (_s17 * 0.005)
    _s19 = 1.0 / 0.005
    _s20 = 0.005 * _s19
    _s21 = _s18 - (_s20 * 0.005)
    _s22 = 1.0 / 0.005
    _s23 = 0.005 * _s22
    _s24 = _s21 - (_s23 * 0.005)
    _s25 = 1.0 / _s24
    _s26 = 0.005 * _s25
    _s27 = 0.005 - (_s26 * 0.005)
    _s28 = 1.0 / _s27
    _s29 = -(_s17 * _s2 + _s20 * _s3 + _s23 * _s4)
    _s30 = _s5 - (_s26 * _s29)
    _s31 = _s1 * _s15
    _s32 = _s2 * _s16
    _s33 = _s3 * _s19
    _s34 = _s4 * _s22
    _s35 = _s29 * _s25
    _s36 = _s30 * _s28
    _s37 = _c5 - (_s17 * _s6 + _s20 * _s7)
    _s38 = -(_s26 * _s37)
    _s39 = _c11 - (_s17 * _c6 + _s20 * _c8)
    _s40 = -(_s26 * _s39)
    _s41 = _c18 - (_s23 * _s10)
    _s42 = _s11 - (_s26 * _s41)
    _s43 = _c23 - (_s23 * _c19)
    _s44 = _c21 - (_s26 * _s43)
    _s45 = _s14
    _s46 = _s6 * _s16
    _s47 = _s7 * _s19
    _s48 = _s37 * _s25
    _s49 = _s38 * _s28
    _s50 = _s15
    _s51 = _c6 * _s16
    _s52 = _c8 * _s19
    _s53 = _s39 * _s25
    _s54 = _s40 * _s28
    _s55 = _s14
    _s56 = _s10 * _s22
    _s57 = _s41 * _s25
    _s58 = _s42 * _s28
    _s59 = _s15
    _s60 = _c19 * _s22
    _s61 = _s43 * _s25
    _s62 = _s44 * _s28
    _s63 = _s45 + _s6 * _s46 + _s7 * _s47 + _s37 * _s48 + _s38 * _s49
    _s64 = _c6 * _s46 + _c8 * _s47 + _s39 * _s48 + _s40 * _s49
    _s65 = _s50 + _c6 * _s51 + _c8 * _s52 + _s39 * _s53 + _s40 * _s54
    _s66 = _s45 + _s41 * _s48 + _s42 * _s49
    _s67 = _s41 * _s53 + _s42 * _s54
    _s68 = _s55 + _s10 * _s56 + _s41 * _s57 + _s42 * _s58
    _s69 = _s43 * _s48 + _s44 * _s49
    _s70 = _s50 + _s43 * _s53 + _s44 * _s54
    _s71 = _c19 * _s56 + _s43 * _s57 + _s44 * _s58
    _s72 = _s59 + _c19 * _s60 + _s43 * _s61 + _s44 * _s62
    _s73 = _s6 * _s32 + _s7 * _s33 + _s37 * _s35 + _s38 * _s36
    _s74 = -(_s8 + _s73)
    _s75 = _s31 + _c6 * _s32 + _c8 * _s33 + _s39 * _s35 + _s40 * _s36
    _s76 = -(_s9 + _s75)
    _s77 = _s10 * _s34 + _s41 * _s35 + _s42 * _s36
    _s78 = -(_s12 + _s77)
    _s79 = _s31 + _c19 * _s34 + _s43 * _s35 + _s44 * _s36
    _s80 = -(_s13 + _s79)
    _s81 = 1.0 / _s63
    _s82 = _s64 * _s81
    _s83 = _s66 * _s81
    _s84 = _s69 * _s81
    _s85 = _s65 - (_s82 * _s64)
    _s86 = _s67 - (_s83 * _s64)
    _s87 = _s68 - (_s83 * _s66)
    _s88 = _s70 - (_s84 * _s64)
    _s89 = _s71 - (_s84 * _s66)
    _s90 = _s72 - (_s84 * _s69)
    _s91 = 1.0 / _s85
    _s92 = _s86 * _s91
    _s93 = _s88 * _s91
    _s94 = _s87 - (_s92 * _s86)
    _s95 = _s89 - (_s93 * _s86)
    _s96 = _s90 - (_s93 * _s88)
    _s97 = 1.0 / _s94
    _s98 = _s95 * _s97
    _s99 = _s96 - (_s98 * _s95)
    _s100 = 1.0 / _s99
    _s101 = _s76 - (_s82 * _s74)
    _s102 = _s78 - (_s83 * _s74 + _s92 * _s101)
    _s103 = _s80 - (_s84 * _s74 + _s93 * _s101 + _s98 * _s102)
    _s104 = _s74 * _s81
    _s105 = _s101 * _s91
    _s106 = _s102 * _s97
    _s107 = _s103 * _s100
    _s108 = _s106 - (_s98 * _s107)
    _s109 = _s105 - (_s92 * _s108 + _s93 * _s107)
    _s110 = _s104 - (_s82 * _s109 + _s83 * _s108 + _s84 * _s107)
    out[7] = _s110
    out[8] = _s109
    out[9] = _s108
    out[10] = _s107
    out[11] = 1.0 if m > 0.0 and m > 0.0 and _s24 > 1e-12 * _s0 and _s27 > 1e-12 * 0.005 and _s63 > 0.0 and _s85 > 1e-12 * _s65 and _s94 > 1e-12 * _s68 and _s99 > 1e-12 * _s72 else 0.0
