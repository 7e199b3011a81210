"""The model's parameters for the peers, read from uhp.Params() (paper Table 1
with the model's assumptions: uhp_kin::Params::TABLE1, docs/model.md Sec. 2),
so that a peer computes with the values the Rust model uses."""
import math

import uhp

_P = uhp.Params()

L1, L2, L3, L4, L6, L8, L10 = (_P.l1, _P.l2, _P.l3, _P.l4, _P.l6, _P.l8, _P.l10)
R_M = tuple(_P.r_m)
K_S = tuple(_P.k_s)
N0 = tuple(_P.n0)
M_E = (_P.m_e1, _P.m_e2, _P.m_e3, _P.m_et)  # E1, E2, E3, ET
# Inertias (x, y, z), y along the element; gimbal-frame diagonal = (x, z, y).
I_E = tuple((i["x"], i["y"], i["z"]) for i in (_P.i_e1, _P.i_e2, _P.i_e3, _P.i_et))
C_E1, C_E2, C_E3, C_ET = _P.c_e1, _P.c_e2, _P.c_e3, _P.c_et
GRAVITY = _P.gravity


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
assert math.isclose(MAX_TILT, _P.max_tilt(), rel_tol=1e-15)
