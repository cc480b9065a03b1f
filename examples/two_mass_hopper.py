"""A two-mass vertical hopper over two hops: a user model written from docs/writing-a-model.md.

A body (mass m_b, uncertain) and a foot (mass m_f = 0.1 kg) are joined by a leg: a linear
spring (stiffness k, uncertain, rest length ℓ₀ = 0.3 m) and damper (damping c, uncertain) with
a force actuator u in parallel.  The leg force, positive when it pushes body and foot apart, is

    F = k (ℓ₀ − ℓ) − c ℓ̇ + u,    ℓ = z_b − z_f.

States (z_b, z_f, ż_b, ż_f) [m, m, m/s, m/s]: body and foot height above the ground and their
rates; input u [N]; parameters (m_b [kg], k [N/m], c [N s/m]).

* **flight** (``flight1``, ``flight2``): m_b z̈_b = F − m_b g, m_f z̈_f = −F − m_f g.
* **stance** (``stance1``, ``stance2``): the foot rests on the ground (ż_f = 0, z̈_f = 0),
  m_b z̈_b = F − m_b g, and the ground pushes the foot up with G = F + m_f g.
* **touchdown** flight → stance: guard = foot height z_f (positive in flight, crossing zero
  from above); reset: a plastic impact of the foot, ż_f⁺ = 0 (the body keeps its velocity:
  the leg force is finite).
* **liftoff** stance1 → flight2: guard = G (positive in stance, crossing zero from above when
  the leg pulls the foot off the ground); reset: the identity.

Constraints: ``stroke`` = ℓ − ℓ_min ≥ 0 (the leg does not bottom out, ℓ_min = 0.15 m) in every
mode; ``foot_height`` = z_f in flight; ``G`` ≥ 0 in stance.  ``foot_height`` is the touchdown
guard itself and ``G`` in stance1 the liftoff guard itself (each zero at its planned switch), so
a problem must not make those robust; ``G`` in stance2 is the no-liftoff condition after the
second landing.  The modes are four (two of each kind) because the plan's mode sequence names
each mode once.
"""

import sympy as sp

from sqp_robust.model import ExplicitDynamics, Mode, Transition, constraints, make_model

GRAVITY = 9.81           # m/s²
FOOT_MASS = 0.1          # m_f [kg]
REST_LENGTH = 0.3        # ℓ₀ [m]
MIN_LENGTH = 0.15        # ℓ_min [m], the leg's mechanical stop
NOMINAL_PARAMETERS = (1.0, 400.0, 2.0)     # (m_b [kg], k [N/m], c [N s/m])
X0 = (0.5, 0.2, 0.0, 0.0)                  # released at rest, leg at its rest length
MODES = ("flight1", "stance1", "flight2", "stance2")
UNITS = {"z_b": "m", "z_f": "m", "zdot_b": "m/s", "zdot_f": "m/s", "u": "N", "G": "N",
         "stroke": "m", "foot_height": "m"}


def build_model():
    zb, zf, zbd, zfd = sp.symbols("z_b z_f zdot_b zdot_f")
    u = sp.Symbol("u")
    mb, k, c = sp.symbols("m_b k c")
    g, mf = sp.Float(GRAVITY), sp.Float(FOOT_MASS)
    leg = zb - zf
    force = k * (sp.Float(REST_LENGTH) - leg) - c * (zbd - zfd) + u
    ground = force + mf * g
    stroke = leg - sp.Float(MIN_LENGTH)
    flight_field = sp.Matrix([zbd, zfd, force / mb - g, -force / mf - g])
    # in stance the foot is at rest: ż_f = 0 there, so the leg rate is ż_b alone
    stance_force = force.subs(zfd, 0)
    stance_field = sp.Matrix([zbd, 0, stance_force / mb - g, 0])
    modes = []
    for hop in ("1", "2"):
        modes.append(Mode(f"flight{hop}", ExplicitDynamics(flight_field),
                          constraints(foot_height=zf, stroke=stroke)))
        modes.append(Mode(f"stance{hop}", ExplicitDynamics(stance_field),
                          constraints(G=ground.subs(zfd, 0), stroke=stroke)))
    touchdown_reset = sp.Matrix([zb, zf, zbd, 0])
    transitions = [
        Transition("flight1", "stance1", guard=zf, reset=touchdown_reset),
        Transition("stance1", "flight2", guard=ground.subs(zfd, 0)),
        Transition("flight2", "stance2", guard=zf, reset=touchdown_reset)]
    return make_model(
        "two_mass_hopper", states=[zb, zf, zbd, zfd], inputs=[u], parameters=[mb, k, c],
        nominal_parameters=NOMINAL_PARAMETERS, modes=modes, transitions=transitions,
        description="Two-mass vertical hopper (body and foot on an actuated spring-damper "
                    "leg) over two hops (user model)")


def passive_guess(p=NOMINAL_PARAMETERS, push=(0.0, 0.0, 0.0)):
    """Switch times of the three planned switches under constant inputs ``push`` (one per
    mode before each switch) from X0, by event location (SciPy, tight tolerances): the
    problem file's initial-guess time steps are the durations / N."""
    import numpy as np
    from scipy.integrate import solve_ivp

    mb, k, c = p
    x, t, times = np.array(X0, dtype=float), 0.0, []
    for i, u in enumerate(push):
        stance = i % 2 == 1

        def force(s):
            return k * (REST_LENGTH - (s[0] - s[1])) - c * (s[2] - s[3]) + u

        def rhs(_, s):
            f = force(s)
            if stance:
                return [s[2], 0.0, f / mb - GRAVITY, 0.0]
            return [s[2], s[3], f / mb - GRAVITY, -f / FOOT_MASS - GRAVITY]

        def guard(_, s):
            return force(s) + FOOT_MASS * GRAVITY if stance else s[1]

        guard.terminal, guard.direction = True, -1
        # the foot starts on the ground in flight2: integrate past the guard's arming
        start = t + (1e-3 if i == 2 else 0.0)
        if i == 2:
            x = solve_ivp(rhs, (t, start), x, rtol=1e-12, atol=1e-12).y[:, -1]
        sol = solve_ivp(rhs, (start, start + 2.0), x, events=guard, rtol=1e-12, atol=1e-12)
        t = float(sol.t_events[0][0])
        x = sol.y_events[0][0].copy()
        if not stance:
            x[3] = 0.0
        times.append(t)
    return tuple(times)
