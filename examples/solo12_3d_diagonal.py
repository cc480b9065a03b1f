"""Solo-12 in 3-D (examples/solo12_3d.py) landing on a diagonal pair: flight → FL → FL_HR.

The same robot, actuation, uncertain parameters and rows as examples/solo12_3d.py; only the
planned sequence differs: the front-left foot first, then the hind-right one (the diagonal),
the other two (FR, HL) held up (robust height rows, ``unplanned_contact``).

Why the diagonal (docs/notes/2026-12-25-solo12-3d-impact.md): at the second touchdown the
plastic impact also acts on the planted FL foot, Λ_FL = −[(J M⁻¹ Jᵀ)⁻¹]_{FL,k} v_k⁻ (its own
velocity is zero), a coupling through the base of ~10⁻³ of the new foot's own term.  For the
front pair (k = FR) the coupling pulls FL (Λ_FL,z < 0 for a downward v_FR: the touchdown
problem's infeasible ``FL_impulse_z``); for the diagonal (k = HR) it pushes FL down.

    sqp-robust solve examples/solo12_3d_diagonal_touchdown.json \
        --model-file examples/solo12_3d_diagonal.py
"""

import solo12_3d  # the robot and its rows (a model file's directory is on sys.path)

DATA_FILES = ("../models/urdf/solo12.urdf", "solo12_3d.py")
STANCES = (("flight", ()), ("FL", ("FL",)), ("FL_HR", ("FL", "HR")))


def build_model():
    return solo12_3d.build_model_of(
        STANCES, "solo12_3d_diagonal",
        "Solo-12 (URDF, example-robot-data) in 3-D, landing flight→FL→FL+HR (diagonal pair) "
        "with an off-centre payload")
