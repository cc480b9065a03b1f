"""``sqp-robust montecarlo RESULT --engine mujoco``: the Monte Carlo of
:mod:`sqp_robust.analysis.montecarlo` with the samples replayed in MuJoCo instead of the
project's accurate replay (issue 37; optional ``validate`` extra).

The same draws (:mod:`sqp_robust.analysis.sampling`: for a seed the samples of the accurate
Monte Carlo), the same JSON (:class:`~sqp_robust.analysis.montecarlo.MonteCarloResult`:
counts, Clopper–Pearson intervals, every failure with its sample) plus ``engine`` and
``mujoco`` (the contact settings, time step, check period and MuJoCo's version); the replay
and its failure labels are :func:`sqp_robust.analysis.mujoco_rollout.replay_rollout`'s.  No
coverage (MuJoCo's trajectories are not compared with the tube), no traces, no self-check.
Only models with an MJCF: the built-in ``planar_quadruped``.
"""

from __future__ import annotations

import time
from dataclasses import asdict
from typing import Optional

import numpy as np

from sqp_robust.analysis import mujoco_replay as mr
from sqp_robust.models import planar_quadruped as pq

MJCF_MODELS = ("planar_quadruped",)     # models with an MJCF (mujoco_replay.quadruped_mjcf)

CONTACTS = ("coulomb", "sticking")      # the impact laws of --mujoco-contact

DEFAULT_TIMESTEP = 5e-5                 # s (the 625-sample runs of the impact note)

DEFAULT_CHECK_EVERY = 10

LABELS = ("unplanned_contact", "front_slip", "rear_slip", "impact_slip", "front_liftoff",
          "rear_liftoff", "missed_touchdown")     # the MuJoCo replay's failure labels


def contact_settings(contact: str = "coulomb",
                     timestep: float = DEFAULT_TIMESTEP) -> mr.ContactSettings:
    """``coulomb``: μ = 0.5 throughout, a real foot's impact; ``sticking``: the impact the plan
    assumes (μ = 10), a slip when |F_t| > 0.5 F_n or, over the impact window, |Λ_t| > 0.5 Λ_n."""
    if contact == "coulomb":
        return mr.ContactSettings(timestep=timestep)
    if contact == "sticking":
        return mr.ContactSettings(timestep=timestep, friction=10.0, force_ratio=pq.FRICTION)
    raise ValueError(f"contact must be one of {', '.join(CONTACTS)}, got {contact!r}")


def mjcf_support(model, model_file: Optional[str]) -> Optional[str]:
    """Why ``model`` cannot be replayed in MuJoCo (one line), or None if it can."""
    if model_file or model.name not in MJCF_MODELS:
        where = f" of {model_file}" if model_file else ""
        return (f"model {model.name}{where} has no MJCF (MuJoCo replays only the built-in "
                f"{', '.join(MJCF_MODELS)})")
    if tuple(model.parameter_names) != ("m", "I", "k", "b"):
        return f"model {model.name}'s parameters are not (m, I, k, b)"
    return None


def mujoco_monte_carlo(problem, result, samples: int = 100, sampling: str = "ellipsoid",
                       seed: Optional[int] = 0, contact: str = "coulomb",
                       timestep: float = DEFAULT_TIMESTEP,
                       check_every: int = DEFAULT_CHECK_EVERY, certify: Optional[float] = None,
                       progress=None):
    """The Monte Carlo report of ``result`` (a solve result of ``problem``) replayed in MuJoCo
    (module docstring); ``progress``: a stream told the start and the end."""
    import mujoco

    from sqp_robust.analysis.chunks import ChunkSummary, FailureTable
    from sqp_robust.analysis.montecarlo import MonteCarloResult
    from sqp_robust.analysis.mujoco_rollout import replay_rollout
    from sqp_robust.analysis.sampling import sample_initial_states, sample_parameters
    from sqp_robust.analysis.statistics import CONFIDENCE, certification_samples, upper_bound
    from sqp_robust.problem.loading import load_problem
    from sqp_robust.replays.options import IntegratorOptions
    from sqp_robust.replays.plan import ReplayPlan
    from sqp_robust.results.solve_result import as_solve_result

    problem = load_problem(problem)
    result = as_solve_result(result, problem)
    model = problem.compiled_model()
    why = mjcf_support(model, result.model_file)
    if why is not None:
        raise ValueError(why)
    settings = contact_settings(contact, timestep)
    plan = ReplayPlan.from_result(result, problem)
    if certify is not None:
        samples = certification_samples(certify)
    P = sample_parameters(problem.p_nominal, problem.delta_max, samples, sampling, seed)
    X0 = sample_initial_states(problem.x0, problem.x0_delta, samples, sampling, seed)
    if progress is not None:
        progress.write(f"montecarlo: replaying {problem.name} in MuJoCo {mujoco.__version__} "
                       f"with {samples} {sampling} samples (seed {seed}), {contact} impacts, "
                       f"time step {timestep:g} s, checks every {check_every} steps\n")
    start = time.perf_counter()
    rep = replay_rollout(plan, P, X0, settings=settings, check_every=check_every)
    elapsed = time.perf_counter() - start
    failed = np.flatnonzero(rep.failure != None)  # noqa: E711  (object array)
    modes = np.array(plan.modes, dtype=object)
    in_mode = (rep.touchdowns[failed] < rep.failure_time[failed, None]).sum(axis=1)
    table = FailureTable(failed, rep.failure[failed].astype(object), rep.failure_time[failed],
                         modes[np.minimum(in_mode, len(modes) - 1)],
                         np.full(failed.size, None, dtype=object), np.full(failed.size, np.nan),
                         P[failed], None if X0 is None else X0[failed] - plan.x0)
    counts = {label: int(np.sum(rep.failure[failed] == label)) for label in LABELS}
    summary = ChunkSummary(int(samples), counts, table, time_s=elapsed)
    if progress is not None:
        progress.write(f"montecarlo: {failed.size}/{samples} failed, MuJoCo replay "
                       f"{elapsed:.3f} s ({samples / elapsed:.1f} samples/s)\n")
    cert = None
    if certify is not None:
        bound = upper_bound(failed.size, samples)
        cert = {"target": certify, "confidence": CONFIDENCE, "samples": int(samples),
                "upper_bound": bound, "shown": bound <= certify}
    engine = {"version": mujoco.__version__, "contact": contact, "check_every": check_every,
              "integrator": "implicitfast", "cone": "elliptic", **asdict(settings)}
    return MonteCarloResult(
        result.problem.name, result.robust, int(samples), sampling, seed,
        {"names": list(model.parameter_names), "nominal": problem.p_nominal.tolist(),
         "delta_max": problem.delta_max.tolist()},
        IntegratorOptions(), summary, elapsed, (), None, cert,
        {"engine": "mujoco", "integrator": {"integrator": "mujoco", "timestep": timestep},
         "mujoco": engine})
