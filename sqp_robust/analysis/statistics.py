"""The failure probability's statistics: Clopper–Pearson intervals and bounds, and how many
failure-free samples certify p_fail ≤ P at 95 % confidence."""

from __future__ import annotations

import math

from scipy.stats import beta

from sqp_robust.analysis.sampling import (  # noqa: F401
    SAMPLINGS,
    X0_SEED_OFFSET,
    sample_initial_states,
    sample_parameters,
)

CONFIDENCE = 0.95


def clopper_pearson(failed: int, samples: int, level: float = CONFIDENCE) -> tuple[float, float]:
    """Two-sided Clopper–Pearson interval for a binomial proportion (failed of samples)."""
    alpha = 1.0 - level
    lo = 0.0 if failed == 0 else float(beta.ppf(alpha / 2, failed, samples - failed + 1))
    hi = 1.0 if failed == samples else float(beta.ppf(1 - alpha / 2, failed + 1, samples - failed))
    return lo, hi


def upper_bound(failed: int, samples: int, level: float = CONFIDENCE) -> float:
    """One-sided Clopper–Pearson upper confidence bound on p_fail."""
    return 1.0 if failed == samples else float(beta.ppf(level, failed + 1, samples - failed))


MIN_CERTIFY = 1e-9      # 3.0e9 samples at 95 %: a Monte Carlo certificate stops making sense


def certification_samples(target: float, level: float = CONFIDENCE) -> int:
    """Fewest samples with which zero failures show p_fail ≤ target at ``level`` confidence
    (n = ⌈ln(1 − level) / ln(1 − target)⌉ ≈ 3/target at 95 %); ``target`` ≥ MIN_CERTIFY."""
    if not MIN_CERTIFY <= target < 1.0:
        raise ValueError(f"certify target must lie in [{MIN_CERTIFY:g}, 1), got {target!r}")
    return int(math.ceil(math.log(1.0 - level) / math.log1p(-target)))


def probability_json(failed: int, samples: int) -> dict:
    lo, hi = clopper_pearson(failed, samples)
    return {"estimate": failed / samples, "ci95": [lo, hi], "method": "clopper-pearson"}
