"""Table 1 with the model's assumptions (uhp_kin::Params::TABLE1, docs/model.md Sec. 2), for the peers."""
import math

L1, L2, L3, L4, L6, L8, L10 = 0.575, 0.15, 0.18, 0.46, 0.202, 0.268, 0.662
R_M = (0.047, 0.047)
K_S = (4000.0, 4000.0, 4000.0, 4000.0)
N0 = (0.03, 0.03, 0.03, 0.03)
M_E = (0.882, 1.25, 1.23, 1.55)  # E1, E2, E3, ET
# Table 1 inertias (x, y, z), y along the element; gimbal-frame diagonal = (x, z, y).
I_E = ((13.5e-3, 0.49e-3, 13.4e-3), (9.7e-3, 0.59e-3, 9.51e-3), (4.9e-3, 1.96e-3, 3.61e-3), (40e-3, 13.5e-3, 28e-3))
C_E1, C_E2, C_E3, C_ET = -0.09, 0.23, 0.235, 0.0
GRAVITY = 9.81


def gimbal_diag(i):
    return (i[0], i[2], i[1])


def _add(a, b):
    return tuple(x + y for x, y in zip(a, b))


# Gimbal-frame diagonal inertia of the bar (E1 + E2) and the transverse line (E3 + ET).
J_BAR = _add(gimbal_diag(I_E[0]), gimbal_diag(I_E[1]))
J_TRANS = _add(gimbal_diag(I_E[2]), gimbal_diag(I_E[3]))
# Cable anchors P_A, P_B, P_C, P_D.
ANCHORS = ((-L1, 0.0, 0.0), (0.0, L1, 0.0), (L2, 0.0, 0.0), (0.0, -L2, 0.0))
MAX_TILT = math.asin(L6 / L10)
