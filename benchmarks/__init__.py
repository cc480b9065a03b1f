"""sqp-robust's benchmarks, grouped by purpose; run each from the repository root as a module::

    python -m benchmarks.performance.run          # solve times, iterations, replay throughput
    python -m benchmarks.comparisons.compare_ipopt
    python -m benchmarks.studies.corpus --quick
    python -m benchmarks.guard.regression --out before.json

``performance/`` times the solver, the replay and code generation; ``comparisons/`` measures
against other tools (Ipopt on the paper's formulation, MuJoCo); ``studies/`` are the measured
studies behind docs/notes/; ``guard/`` holds what keeps the project honest (the regression
guard, the README's generated numbers).  :mod:`benchmarks.harness` is what they share.
"""
