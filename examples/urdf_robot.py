"""A real robot from its URDF: Solo-12 (models/urdf/solo12.urdf) landing, reduced to the plane.

The description is the Solo-12 of the ``example-robot-data`` package (BSD-3-Clause,
models/urdf/LICENSE.solo12): 12 joints, 2.50 kg.  Its planar reduction (docs/urdf.md):

* base: a planar floating base (x, z, pitch θ) at the base link's frame;
* the abduction joints (``*_HAA``, about x) are held at 0;
* the right legs move with the left ones (``FR_* → FL_*``, ``HR_* → HL_*``), so each planar leg
  is a mirrored pair, its masses and inertias summed, and its joint torque the sum of two
  motors' (hence the limit of twice a motor's 2.7 N m);
* coordinates q = (x, z, θ, front_hfe, front_kfe, rear_hfe, rear_kfe): the URDF's own joint
  values (relative, its sign: a positive HFE swings the leg backwards);
* the feet are point contacts at the ``FL_FOOT`` / ``HL_FOOT`` frames.

Actuation: Solo is run under joint impedance control at its motor drivers; here each joint
torque is τ_j = u_j − K_p (q_j − q_stand) − K_d q̇_j about the standing pose, with the inputs u
the planned feedforward torques, and constraints ``<joint>_torque_hi/_lo`` keep τ within the
motors' ±5.4 N m.  (With the bare torques as inputs, K_p = K_d = 0, the open-loop double
stance is unstable: the tubes grow by hundreds of newtons within 0.3 s, and the robust solve
did not converge — docs/urdf.md.)

Uncertain: the base mass ``m_base`` (URDF 1.161 kg ± 0.15), a payload ``m_payload`` on top of
the base (0.3 ± 0.2 kg at 5 cm forward and 5 cm above the base frame) and the ground height
``h`` (0 ± 2 cm).  Modes flight → front_stance → double_stance as the built-in quadruped's,
with the guards the foot heights above the ground.  ``front_sink`` / ``rear_sink`` (the
foot's downward speed minus 0.1 m/s, before its touchdown): without them the optimiser
pulls the foot up to meet the ground at zero speed, a grazing switch that the method's
transversality condition (eq. 10) excludes.

    sqp-robust solve examples/urdf_robot_landing.json --model-file examples/urdf_robot.py
    python examples/urdf_robot.py figure nominal.json robust.json -o solo_landing.png
"""

import argparse
from pathlib import Path

import sympy as sp

from sqp_robust.model import (LagrangianDynamics, LinkMass, Mode, Parameter, Payload,
                              PlasticImpact, Transition, constraints, make_model, planar_robot,
                              read_urdf)

DATA_FILES = ("../models/urdf/solo12.urdf",)
FRICTION = 0.6
KP, KD = 6.0, 0.3   # joint impedance of a leg pair [N m/rad, N m s/rad]: two drivers' 3, 0.15
MOTOR_LIMIT = 5.4   # N m: a leg pair's two motors, 2.7 N m each
STANCE = {"front_hfe": 0.8, "front_kfe": -1.6, "rear_hfe": -0.8, "rear_kfe": 1.6}
MIN_SINK = 0.1      # m/s: the least downward speed of a foot before its planned touchdown
ABDUCTION = ("FL_HAA", "FR_HAA", "HL_HAA", "HR_HAA")
MERGE = {"FR_HFE": "FL_HFE", "FR_KFE": "FL_KFE", "HR_HFE": "HL_HFE", "HR_KFE": "HL_KFE"}
NAMES = {"FL_HFE": "front_hfe", "FL_KFE": "front_kfe", "HL_HFE": "rear_hfe",
         "HL_KFE": "rear_kfe"}
FEET = {"front": "FL_FOOT", "rear": "HL_FOOT"}
UNITS = {"x": "m", "z": "m", "theta": "rad", "xdot": "m/s", "zdot": "m/s",
         "thetadot": "rad/s", **{j: "rad" for j in NAMES.values()},
         **{f"{j}dot": "rad/s" for j in NAMES.values()},
         **{f"tau_{j}": "N m" for j in NAMES.values()},
         "front_Fz": "N", "rear_Fz": "N", "front_height": "m", "rear_height": "m",
         **{f"{leg}_slip_{side}": "N" for leg in FEET for side in ("pos", "neg")}}


def robot():
    """The planar Solo-12 (a PlanarRobot) with its uncertain parameters."""
    description = read_urdf(Path(__file__).parent / DATA_FILES[0])
    return planar_robot(description, base="floating", coordinates="relative",
                        fixed_joints={j: 0.0 for j in ABDUCTION}, merge=MERGE, names=NAMES,
                        uncertain=[LinkMass("base_link", "m_base", delta=0.15),
                                   Payload("base_link", "m_payload", at=(0.05, 0.0, 0.05),
                                           nominal=0.3, delta=0.2),
                                   Parameter("h", nominal=0.0, delta=0.02)])


def build_model():
    rb = robot()
    q, qd = rb.coordinates, rb.velocities
    joints = [str(s) for s in q[3:]]
    u = sp.symbols([f"tau_{j}" for j in joints])
    h = sp.Symbol("h")
    # each joint under its drivers' impedance law about the standing pose, u feedforward
    torques = {j: u_j - sp.Float(KP) * (q_j - sp.Float(STANCE[j])) - sp.Float(KD) * qd_j
               for j, u_j, q_j, qd_j in zip(joints, u, q[3:], qd[3:])}
    forces = rb.passive_forces + rb.coordinate_forces(torques)
    motors = {}
    for j in joints:        # the joint torque within the two motors' limit
        motors[f"{j}_torque_hi"] = sp.Float(MOTOR_LIMIT) - torques[j]
        motors[f"{j}_torque_lo"] = sp.Float(MOTOR_LIMIT) + torques[j]
    mass, mu = rb.mass_matrix, sp.Float(FRICTION)
    front, rear = rb.point(FEET["front"]), rb.point(FEET["rear"])
    # the feet's downward speed [m/s]: a planned touchdown must cross the ground, not graze it
    front_sink = -(front.jacobian(q) * sp.Matrix(qd))[1]
    rear_sink = -(rear.jacobian(q) * sp.Matrix(qd))[1]
    fx, fz, rx, rz = sp.symbols("front_Fx front_Fz rear_Fx rear_Fz")
    flight = Mode("flight", LagrangianDynamics(mass, forces),
                  constraints(front_height=front[1] - h, rear_height=rear[1] - h,
                              front_sink=front_sink - sp.Float(MIN_SINK), **motors))
    front_stance = Mode(
        "front_stance", LagrangianDynamics(mass, forces, ("front",)),
        constraints(front_Fz=fz, front_slip_pos=mu * fz + fx, front_slip_neg=mu * fz - fx,
                    rear_height=rear[1] - h, rear_sink=rear_sink - sp.Float(MIN_SINK), **motors))
    double_stance = Mode(
        "double_stance", LagrangianDynamics(mass, forces, ("front", "rear")),
        constraints(front_Fz=fz, front_slip_pos=mu * fz + fx, front_slip_neg=mu * fz - fx,
                    rear_Fz=rz, rear_slip_pos=mu * rz + rx, rear_slip_neg=mu * rz - rx,
                    **motors))
    return make_model(
        "solo12_planar", states=list(q) + list(qd), inputs=u, parameters=rb.parameters,
        nominal_parameters=rb.nominal_parameters, coordinates=q, velocities=qd,
        contact_points={"front": front, "rear": rear},
        modes=[flight, front_stance, double_stance],
        transitions=[
            Transition("flight", "front_stance", guard=front[1] - h, reset=PlasticImpact()),
            Transition("front_stance", "double_stance", guard=rear[1] - h,
                       reset=PlasticImpact())],
        description="Solo-12 (URDF, example-robot-data) reduced to the sagittal plane, "
                    "landing flight→front→double stance", units=UNITS)


def stick_figure():
    """x ↦ polylines of the planar Solo-12 (front leg blue, rear leg red, as the built-in)."""
    return robot().stick_figure(colours={"FL_HAA": "tab:blue", "HL_HAA": "tab:red"},
                                labels={"FL_HAA": "front leg", "HL_HAA": "rear leg"})


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="figures of the planar Solo-12 plans")
    sub = parser.add_subparsers(dest="command", required=True)
    fig = sub.add_parser("figure", help="stick figures of solve results (PNG)")
    fig.add_argument("results", nargs="+")
    fig.add_argument("-o", "--out", required=True)
    args = parser.parse_args(argv)
    plan_figure(args.results, args.out)
    return 0


FRAME_SPACING = 0.5      # m between the stick-figure frames of a strip


def plan_figure(paths, out, frames=7):
    """One stick-figure strip per plan (frames at equal times, each shifted by a multiple
    of FRAME_SPACING along x), and the planned normal forces and friction-cone margins of
    both feet against time (solid: the first plan, dashed: the second)."""
    import json

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    results = [json.loads(Path(p).read_text()) for p in paths]
    draw = stick_figure()
    fig, axes = plt.subplots(len(results) + 2, 1, figsize=(9.0, 2.4 * len(results) + 4.0),
                             gridspec_kw={"height_ratios": [1.0] * len(results) + [0.8, 0.8]})
    for ax, res in zip(axes, results):
        t = np.concatenate([m["t"] for m in res["modes"]])
        x = np.concatenate([m["x"] for m in res["modes"]])
        for n, idx in enumerate(np.linspace(0, len(t) - 1, frames).round().astype(int)):
            shift = FRAME_SPACING * n
            for line in draw(x[idx]):
                pts = np.asarray(line["points"])
                ax.plot(pts[:, 0] + shift, pts[:, 1], color=line["colour"], lw=line["width"],
                        marker=line.get("marker"), ms=2.5,
                        label=line["label"] if n == 0 else None)
            ax.text(shift + x[idx][0], 0.42, f"{t[idx]:.3f} s", ha="center", fontsize=7)
        ax.axhline(0.0, color="0.4", lw=1, label="ground (nominal h = 0)")
        ax.set_aspect("equal")
        ax.set_ylim(-0.03, 0.47)
        ax.set_ylabel("z [m]")
        ax.set_xlabel(f"x [m] (frame k drawn at x + {FRAME_SPACING} k m)", fontsize=8)
        ax.set_title(f"{res['problem']}, {res['formulation']} plan: {res['status']}, cost "
                     f"{res['cost']:.4g}", fontsize=9)
        ax.legend(fontsize=6, loc="upper center", bbox_to_anchor=(0.5, -0.3), ncol=4,
                  frameon=False)
    force_ax, cone_ax = axes[-2], axes[-1]
    for res, style in zip(results, ("-", "--", ":")):
        rows = {(c["mode"], c["name"]): c for c in res["constraints"]}
        for (mode, name), c in rows.items():
            leg = name.split("_")[0]
            colour = "tab:blue" if leg == "front" else "tab:red"
            label = f"{leg} ({res['formulation']})" if mode == "double_stance" else None
            if name.endswith("_Fz"):
                force_ax.plot(c["t"], c["value"], style, color=colour, lw=1.2, label=label)
            if name.endswith("_slip_pos"):
                other = np.asarray(rows[(mode, name.replace("_pos", "_neg"))]["value"])
                cone_ax.plot(c["t"], np.minimum(c["value"], other), style, color=colour,
                             lw=1.2, label=label)
    for ax, what in ((force_ax, "normal force F_z [N]"),
                     (cone_ax, "friction margin\nμF_z − |F_x| [N]")):
        ax.axhline(0.0, color="0.4", lw=0.8)
        ax.set_ylabel(what, fontsize=8)
        ax.legend(fontsize=6, ncol=2, frameon=False)
    cone_ax.set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(out, dpi=150)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
