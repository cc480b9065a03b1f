"""Writes examples/solo12_3d_landing.json (the problem of examples/solo12_3d.py): the mode
sequence, its intervals and the constraint list, which names every pyramid facet and foot
height of every mode (too many to write by hand consistently).

    python examples/make_solo12_3d_landing.py examples/solo12_3d_landing.json
    python examples/make_solo12_3d_landing.py examples/solo12_3d_touchdown.json --small

``--diagonal`` (implies ``--small``'s intervals and weights): the diagonal landing of
examples/solo12_3d_diagonal.py, flight → FL → FL_HR, the front-right and hind-left legs
held retracted (hip 1.0, knee 2.0 rad in magnitude) by a constant feedforward
``RETRACT_U`` = K_p (q_retracted − q_stand) (the guess's inputs and the hold simulation's),
their feet held up; the terminal target the retracted posture
(docs/notes/2026-12-25-solo12-3d-impact.md: why the diagonal).

    python examples/make_solo12_3d_landing.py examples/solo12_3d_diagonal_touchdown.json --diagonal

``--small``: the first two touchdowns alone (flight → FL → FL+FR, 3 + 2 + 3 intervals), a
3-D case that solves in minutes on this machine.  Its velocities are weighted 0.1 (not 10) in
the terminal cost: the landing goes on after it, and zero joint speeds 5 ms after the second
impact (the hold guess's front knees at 7–8 rad/s: 98 % of its cost of 1924) cannot be
reached with ±2.7 N m — the plan pushed every row to its bound and the SQP crawled
(docs/notes/2026-12-25-solo12-3d-solve.md).

The initial guess (δt of every mode) is :func:`sqp_robust.problem.guess.hold_guess`: the
model's own hybrid dynamics under zero feedforward (the joint law's PD hold of the crouch)
from x₀, each mode ended on its planned guard, the last one at 0.8 of the time to its first
unplanned contact; it also checks that the planned order of touchdowns is the one these
dynamics produce (loads the model: its generated code from the cache, or ~1–3 min cold).

TORQUE_ROWS: the joint-torque limits (24 rows per point) are left out of the problem: with
them the elastic QPs of the first iterations (OSQP, ~3000 rows over 244 dense columns) took
minutes each on this machine; the inputs are bounded (±2.7 N m feedforward) instead.
"""

import json
import sys

LEGS = ("FL", "FR", "HL", "HR")
TORQUE_ROWS = False
DIAGONAL = "--diagonal" in sys.argv[2:]
SMALL = "--small" in sys.argv[2:] or DIAGONAL
MODEL_FILE = "solo12_3d_diagonal.py" if DIAGONAL else "solo12_3d.py"
STANCES = (("flight", ()), ("FL", ("FL",)), ("FL_FR", ("FL", "FR")), ("FL_FR_HL", ("FL", "FR", "HL")))
if SMALL:
    STANCES = STANCES[:3]
if DIAGONAL:
    STANCES = (("flight", ()), ("FL", ("FL",)), ("FL_HR", ("FL", "HR")))
JOINTS = [f"{l}_{j}" for l in LEGS for j in ("HAA", "HFE", "KFE")]
STAND = [0.0, 0.8, -1.6] * 2 + [0.0, -0.8, 1.6] * 2
KP = 3.0                # examples/solo12_3d.py's joint stiffness [N m/rad]
POSE = list(STAND)
if DIAGONAL:            # FR and HL retracted: their feet ~5 cm higher, still under the hips
    POSE[3:6], POSE[6:9] = [0.0, 1.0, -2.0], [0.0, -1.0, 2.0]
RETRACT_U = [KP * (a - b) for a, b in zip(POSE, STAND)]
q0 = [0.0, 0.0, 0.30, 0.0, 0.08, -0.08] + POSE
v0 = [0.1, 0.1, -0.5, 0.3, 0.0, 0.0] + [0.0] * 12
intervals = {"flight": 4, "FL": 3, "FL_FR": 2, "FL_FR_HL": 4}
if SMALL:
    intervals = {"flight": 3, "FL": 2, "FL_FR": 3}
dt = {"flight": 0.016, "FL": 0.0067, "FL_FR": 0.0025, "FL_FR_HL": 0.008}
if SMALL:
    dt = {"flight": 0.0213, "FL": 0.01, "FL_FR": 0.006}
bounds = {"flight": [0.002, 0.02], "FL": [0.001, 0.0125], "FL_FR": [0.001, 0.0125],
          "FL_FR_HL": [0.006, 0.01]}
if SMALL:
    # the front-pair stance ends within 12 ms (HL lands 6 ms after FR under the hold): with
    # 37.5 ms allowed the plan stretched it to the bound, the front feet's forces at the
    # pyramid's facet 2 at its end, and the SQP crawled (steps α = 1/64 at violation 1.6e-3)
    bounds["flight"] = [0.002, 0.025]
    bounds["FL_FR"] = [0.001, 0.004]
if DIAGONAL:            # HR lands later after FL than FR did: FL's stance may last 40 ms
    intervals["FL_HR"], dt["FL_HR"], bounds["FL_HR"] = 3, 0.003, [0.001, 0.004]
    bounds["FL"] = [0.001, 0.02]
modes = [{"name": m, "intervals": intervals[m], "dt_bounds": bounds[m],
          "input_lower": [-2.7] * 12, "input_upper": [2.7] * 12, "input_weights": [0.1] * 12,
          "initial_guess": {"u": list(RETRACT_U), "dt": dt[m]}} for m, _ in STANCES]
cons = []
for i, (m, feet) in enumerate(STANCES):
    nxt = STANCES[i + 1][1] if i + 1 < len(STANCES) else ()
    for leg in feet:
        cons.append({"mode": m, "name": f"{leg}_Fz", "robust": True, "failure": f"{leg}_liftoff"})
        for k in range(4):
            cons.append({"mode": m, "name": f"{leg}_facet{k}", "robust": True, "failure": f"{leg}_slip"})
    for leg in LEGS:
        if leg in feet:
            continue
        if leg in nxt:
            cons.append({"mode": m, "name": f"{leg}_height", "robust": False, "failure": None})
            cons.append({"mode": m, "name": f"{leg}_sink", "robust": False, "failure": None})
        else:
            cons.append({"mode": m, "name": f"{leg}_height", "robust": True, "failure": "unplanned_contact"})
    for j in (JOINTS if TORQUE_ROWS else ()):
        for side in ("hi", "lo"):
            cons.append({"mode": m, "name": f"{j}_torque_{side}", "robust": False, "failure": None})
problem = {
    "name": ("solo12_3d_diagonal_touchdown" if DIAGONAL else "solo12_3d_touchdown") if SMALL
    else "solo12_3d_landing", "model": MODEL_FILE[:-3],
    "description": ("Solo-12 in 3-D (examples/solo12_3d_diagonal.py) landing on the diagonal "
                    "pair: front-left, then hind-right (front-right and hind-left retracted), "
                    "robust to the base mass, the payload's mass and lateral position and the "
                    "ground height") if DIAGONAL else
    ("Solo-12 in 3-D (examples/solo12_3d.py), the first two touchdowns of "
                    "solo12_3d_landing alone: front-left, then front-right, robust to the base "
                    "mass, the payload's mass and lateral position and the ground height")
    if SMALL else "Solo-12 in 3-D (examples/solo12_3d.py) released with lateral, yaw and "
                   "downward motion, nose-down and rolled left, with an off-centre payload: "
                   "touchdowns front-left, front-right, hind-left (tripod, the hind-right foot "
                   "held up), robust to the base mass, the payload's mass and lateral position "
                   "and the ground height",
    "x0": q0 + v0, "substeps": 4,
    "parameters": {"nominal": [1.16115091, 0.3, 0.04, 0.0], "delta_max": [0.15, 0.2, 0.02, 0.02]},
    "modes": modes,
    "terminal_cost": {"weights": [0, 0, 0, 0, 10, 10] + [10] * 12 + [0.1 if SMALL else 10] * 18,
                      "target": [0, 0, 0, 0, 0, 0] + POSE + [0] * 18},
    "constraints": cons, "missed_contact_failure": "missed_touchdown",
    "tube": {"norm": "ellipsoid", "between_points": 3, "event_timing": True, "window_points": 4,
             "second_order": True, "early_branch": "reset_forward"},
    "solver": {"max_iterations": 300},
}


def hold_dts(problem_dict):
    """δt of every mode from the hold simulation (sqp_robust.problem.guess.hold_guess)."""
    from pathlib import Path

    from sqp_robust.compiled.usermodel import load_model_file
    from sqp_robust.problem.guess import hold_guess
    from sqp_robust.problem.loading import load_problem

    model = load_model_file(Path(__file__).with_name(MODEL_FILE))
    guess = hold_guess(load_problem(problem_dict, model=model), u=RETRACT_U)
    print(f"hold guess: switches {[round(t, 6) for t in guess.switch_times]} s, end "
          f"{guess.end_time:.6f} s, first unplanned contact {guess.first_contact}")
    return guess.dts


for mode, dt in zip(modes, hold_dts(problem)):
    mode["initial_guess"]["dt"] = round(dt, 7)
out = sys.argv[1]
with open(out, "w") as fh:
    fh.write(json.dumps(problem, indent=None).replace('{"mode"', '\n    {"mode"'))
    fh.write("\n")
