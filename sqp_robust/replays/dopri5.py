"""Dormand–Prince 5(4): one embedded Runge–Kutta step and its dense output, batched.

Pure kernels for :mod:`sqp_robust.replays.engine`'s accurate replay.  The tableau, the error
weights and the quartic dense output are those of Dormand & Prince (1980) with Shampine's
interpolant, taken from :class:`scipy.integrate.RK45` (the same pair ``solve_ivp``'s default
uses), so that the coefficients are not retyped here.  Every array carries a leading batch axis
(one row per Monte Carlo sample) and every sample has its own step length ``h``.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from scipy.integrate import RK45

NODES = np.asarray(RK45.C, dtype=float)          # c_i, 6 stages
MATRIX = np.asarray(RK45.A, dtype=float)         # a_ij (6, 5)
WEIGHTS = np.asarray(RK45.B, dtype=float)        # b_i of the 5th-order solution
ERROR_WEIGHTS = np.asarray(RK45.E, dtype=float)  # b_i − b̂_i over the 7 stages (FSAL included)
DENSE = np.asarray(RK45.P, dtype=float)          # (7, 4): x(θ) = x + h Σ_i k_i Σ_j P_ij θ^(j+1)
ORDER = 4                                        # of the error estimate (step-size exponent 1/5)
# the 7-stage tableau (nodes, A, weights) with the FSAL stage — the field at the new state —
# as its last row, for a generic explicit Runge–Kutta kernel (sqp_robust.kernels)
TABLEAU = (np.append(NODES, 1.0),
           np.vstack([np.hstack([MATRIX, np.zeros((6, 2))]), np.append(WEIGHTS, 0.0)]),
           np.append(WEIGHTS, 0.0))


def step(field: Callable, x: np.ndarray, t: np.ndarray, h: np.ndarray,
         k_first: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One DOPRI5 step of per-sample length h (n,) from (x, t) (n, n_x).

    ``field(x, t)`` is the vector field of the batch; ``k_first`` = field(x, t) (FSAL).
    Returns (x_new, error estimate (n, n_x), stages K (n, 7, n_x)); K[:, 6] = field(x_new, t+h)
    is the next step's ``k_first``.
    """
    hh = h[:, None]
    K = np.empty((len(x), 7, x.shape[1]))
    K[:, 0] = k_first
    for i in range(1, 6):
        dx = np.matmul(MATRIX[i, :i], K[:, :i]) * hh
        K[:, i] = field(x + dx, t + NODES[i] * h)
    x_new = x + hh * np.matmul(WEIGHTS, K[:, :6])
    K[:, 6] = field(x_new, t + h)
    error = hh * np.matmul(ERROR_WEIGHTS, K)
    return x_new, error, K


def finish(x: np.ndarray, x_new: np.ndarray, K: np.ndarray, h: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x_new, error estimate, K) of a step taken by another kernel on :data:`TABLEAU`."""
    return x_new, h[:, None] * np.matmul(ERROR_WEIGHTS, K), K


def error_norm(error: np.ndarray, x: np.ndarray, x_new: np.ndarray, rtol: float,
               atol: float) -> np.ndarray:
    """RMS of the error scaled by atol + rtol·max(|x|, |x_new|), per sample (n,)."""
    scale = atol + rtol * np.maximum(np.abs(x), np.abs(x_new))
    return np.sqrt(np.mean((error / scale) ** 2, axis=1))


def step_factor(norm: np.ndarray, accepted: np.ndarray) -> np.ndarray:
    """Next-step factor 0.9·norm^(−1/5) clipped to [0.2, 5] (≤ 1 after a rejection); a
    non-finite error estimate shrinks the step by 5."""
    with np.errstate(divide="ignore", invalid="ignore"):
        factor = 0.9 * norm ** (-1.0 / (ORDER + 1))
    factor = np.where(np.isnan(factor), 0.2, factor)
    return np.clip(factor, 0.2, np.where(accepted, 5.0, 1.0))


def dense_coefficients(K: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Q (n, n_x, 4) with x(t + θh) = x + Q @ (θ, θ², θ³, θ⁴)."""
    return h[:, None, None] * np.matmul(np.swapaxes(K, 1, 2), DENSE)


def _powers(theta: np.ndarray) -> np.ndarray:
    """(…, 4): θ, θ², θ³, θ⁴."""
    theta2 = theta * theta
    return np.stack([theta, theta2, theta2 * theta, theta2 * theta2], axis=-1)


def dense_state(x: np.ndarray, Q: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """States at per-sample step fractions θ (n,) → (n, n_x)."""
    return x + np.matmul(Q, _powers(np.asarray(theta, dtype=float))[:, :, None])[..., 0]


def dense_grid(x: np.ndarray, Q: np.ndarray, thetas: np.ndarray) -> np.ndarray:
    """States at the step fractions ``thetas`` (m,) shared by every sample → (n, m, n_x)."""
    return x[:, None, :] + np.swapaxes(np.matmul(Q, _powers(np.asarray(thetas)).T), 1, 2)
