"""Sampling of the uncertainty set (PROBLEMS.md "Sampling").

For a given seed the draws are exactly those of earlier versions (the independent replay of
REFERENCE-COUNTS.md draws the same samples), so failure counts stay comparable across versions.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

SAMPLINGS = ("ellipsoid", "box", "grid")
X0_SEED_OFFSET = 1_000_003  # seed of the initial-state draws = seed + this


def sample_parameters(p_nominal, delta_max, samples: int, sampling: str = "ellipsoid",
                      seed: Optional[int] = 0) -> np.ndarray:
    """Draw ``samples`` parameter vectors (samples, n_p) (PROBLEMS.md "Sampling").

    ``ellipsoid``: uniform in E = {Σ((p − p_n)/Δ)² ≤ 1} (Gaussian direction, radius U^(1/n));
    ``box``: uniform in |p_i − p_n,i| ≤ Δ_i; ``grid``: n points per parameter,
    np.linspace(−1, 1, n) scaled by Δ, so ``samples`` must be n^n_p.  Parameters with Δ_i = 0
    are certain: they stay at p_n,i, and E, the box and the grid live in the remaining n
    dimensions (n = number of Δ_i > 0).  Seeded with ``numpy.random.default_rng(seed)``.
    """
    p_n = np.asarray(p_nominal, dtype=float).reshape(-1)
    delta = np.asarray(delta_max, dtype=float).reshape(-1)
    if p_n.shape != delta.shape:
        raise ValueError(f"p_nominal has {p_n.size} entries but delta_max has {delta.size}")
    if np.any(delta < 0) or not np.all(np.isfinite(delta)):
        raise ValueError("delta_max must be finite and non-negative")
    if isinstance(samples, bool) or int(samples) != samples or samples < 1:
        raise ValueError(f"samples must be a positive integer, got {samples!r}")
    if sampling not in SAMPLINGS:
        raise ValueError(f"unknown sampling {sampling!r}; expected one of {', '.join(SAMPLINGS)}")
    samples = int(samples)
    uncertain = np.nonzero(delta > 0)[0]
    n = uncertain.size
    rng = np.random.default_rng(seed)
    if not n:
        unit = np.zeros((samples, 0))
    elif sampling == "grid":
        per_axis = int(round(samples ** (1.0 / n)))
        if per_axis ** n != samples:
            raise ValueError(f"grid sampling needs samples = n^{n} (n points per uncertain "
                             f"parameter, {n} uncertain), got {samples}; e.g. "
                             f"{max(per_axis, 2) ** n}")
        axes = np.meshgrid(*[np.linspace(-1.0, 1.0, per_axis)] * n, indexing="ij")
        unit = np.stack([a.reshape(-1) for a in axes], axis=-1).reshape(samples, n)
    elif sampling == "box":
        unit = rng.uniform(-1.0, 1.0, size=(samples, n))
    else:
        direction = rng.standard_normal((samples, n))
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
        unit = direction * rng.uniform(size=(samples, 1)) ** (1.0 / n)
    p = np.tile(p_n, (samples, 1))
    p[:, uncertain] += unit * delta[uncertain]
    return p



def sample_initial_states(x0, x0_delta, samples: int, sampling: str = "ellipsoid",
                          seed: Optional[int] = 0) -> Optional[np.ndarray]:
    """Initial states (samples, n_x) from the x₀ uncertainty set, or None without one.

    An independent draw on its own stream (seed + X0_SEED_OFFSET), so that the parameter
    samples stay the same with and without x₀ uncertainty.
    """
    if x0_delta is None:
        return None
    return sample_parameters(x0, x0_delta, samples, sampling,
                             None if seed is None else seed + X0_SEED_OFFSET)
