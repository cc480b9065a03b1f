"""A two-mass vertical hopper over one hop (issue 24's reproduction of a false failure count).

A body (mass m_b, uncertain) and a foot (m_f = 0.1 kg) joined by a leg: a spring (stiffness k,
uncertain, rest length ℓ₀ = 0.3 m) and a damper (c, uncertain) with a force actuator u in
parallel.  The leg force, positive when it pushes body and foot apart, is
F = k (ℓ₀ − ℓ) − c ℓ̇ + u with ℓ = z_b − z_f.

* ``flight`` / ``flight2``: m_b z̈_b = F − m_b g, m_f z̈_f = −F − m_f g;
* ``stance``: the foot rests on the ground (ż_f = 0), m_b z̈_b = F − m_b g, and the ground
  pushes the foot up with ``F_ground`` = F + m_f g;
* touchdown flight → stance: guard z_f, a plastic impact of the foot (ż_f⁺ = 0);
* liftoff stance → flight2: guard **F_ground** — the same quantity the problem labels
  ``early_liftoff`` (it is 0 at the planned liftoff by construction).
"""

import sympy as sp

from sqp_robust.model import ExplicitDynamics, Mode, Transition, constraints, make_model

GRAVITY, FOOT_MASS, REST_LENGTH, MIN_LENGTH, MAX_FORCE = 9.81, 0.1, 0.3, 0.18, 48.0
UNITS = {"z_b": "m", "z_f": "m", "zdot_b": "m/s", "zdot_f": "m/s", "u": "N", "m_b": "kg",
         "k": "N/m", "c": "N s/m", "F_ground": "N", "overload": "N", "stroke": "m",
         "foot_height": "m"}


def build_model():
    zb, zf, zbd, zfd = sp.symbols("z_b z_f zdot_b zdot_f")
    u = sp.Symbol("u")
    mb, k, c = sp.symbols("m_b k c")
    g, mf = sp.Float(GRAVITY), sp.Float(FOOT_MASS)
    leg = zb - zf
    force = k * (sp.Float(REST_LENGTH) - leg) - c * (zbd - zfd) + u
    stance_force = force.subs(zfd, 0)
    ground = stance_force + mf * g
    stroke = leg - sp.Float(MIN_LENGTH)
    flight_field = sp.Matrix([zbd, zfd, force / mb - g, -force / mf - g])
    stance_field = sp.Matrix([zbd, 0, stance_force / mb - g, 0])
    modes = [Mode("flight", ExplicitDynamics(flight_field),
                  constraints(foot_height=zf, stroke=stroke)),
             Mode("stance", ExplicitDynamics(stance_field),
                  constraints(F_ground=ground, overload=sp.Float(MAX_FORCE) - stance_force,
                              stroke=stroke)),
             Mode("flight2", ExplicitDynamics(flight_field), constraints(stroke=stroke))]
    transitions = [Transition("flight", "stance", guard=zf, reset=sp.Matrix([zb, zf, zbd, 0])),
                   Transition("stance", "flight2", guard=ground)]
    return make_model("two_mass_hopper", states=[zb, zf, zbd, zfd], inputs=[u],
                      parameters=[mb, k, c], nominal_parameters=[1.0, 400.0, 2.0],
                      modes=modes, transitions=transitions, units=UNITS,
                      description="Two-mass vertical hopper, one hop (issue 24 reproduction)")
