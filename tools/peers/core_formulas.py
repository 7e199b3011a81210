"""The stateless core written out by hand, as a researcher would: the paper's
kinematics (Eqs. 5-8, 13-16) and the Lagrangian terms with every derivative
derived on paper. Written once over a math namespace `xp`, so the same code
runs vectorised on numpy arrays (numpy_peer.py, blocks of samples) and per
sample on Python floats (python_loop.py, `math`).

Vectors are tuples of 3 components (each a float or an array of samples).
M, c, g: for a point mass on a linkage, M = m J^T J and c = m J^T (J' q'),
J' q' = the second derivative of the position along q' at q'' = 0; a gimbal
(a, b) with metric diag(n(b), J_y) adds diag(n, J_y) and
(n' a' b', -n' a'^2 / 2); the transverse line's gimbal angles phi(q) add
Phi^T N Phi and Phi^T (N phi'' + c_N).
"""
from params import *  # noqa: F401,F403


def dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def scale(a, k):
    return (a[0] * k, a[1] * k, a[2] * k)


def core(xp, q_m1, q_m2, d_a, d_b, qd1, qd2, qdd1, qdd2):
    """The stateless core: SEA forward kinematics, then everything at that q."""
    x_tr, alpha, beta = sea_forward(xp, q_m1, q_m2, d_a, d_b)
    return core_at(xp, x_tr, alpha, beta, q_m1, q_m2, qd1, qd2, qdd1, qdd2)


# Indices into core_at's output tuple (core_out.json's column order).
X_TR, Q, X_CN, J_TR, J_CN, TENSION, F_TR, M, C, G, TAU_C, F_CN = 0, 3, 5, 8, 14, 20, 24, 27, 31, 33, 35, 37


def sea_forward(xp, q_m1, q_m2, d_a, d_b):
    sqrt = xp.sqrt
    # SEA forward kinematics (Eqs. 5-6): sphere + two cable lengths, closed form.
    la = d_a + L1 - R_M[0] * q_m1
    lb = d_b + L1 - R_M[1] * q_m2
    a0 = (la * la - L1 * L1) / (2 * L1)
    a1 = -L3 / L1
    b0 = (L1 * L1 - lb * lb) / (2 * L1)
    b1 = L3 / L1
    qa = a1 * a1 + b1 * b1 + 1
    qb = 2 * (a0 * a1 + b0 * b1) - 2 * L3
    qc = a0 * a0 + b0 * b0
    z = 2 * qc / (-qb + sqrt(qb * qb - 4 * qa * qc))
    x_tr = (a0 + a1 * z, b0 + b1 * z, z)
    alpha = xp.atan2(x_tr[1], L3 - x_tr[2])
    beta = xp.asin(-x_tr[0] / L3)
    return x_tr, alpha, beta


def core_at(xp, x_tr, alpha, beta, q_m1, q_m2, qd1, qd2, qdd1, qdd2):
    """Everything at q = (alpha, beta), with the cables at x_tr."""
    sqrt = xp.sqrt
    # Bar axis u_a, its Jacobian columns and its second derivative along q'.
    sa, ca_, sb, cb = xp.sin(alpha), xp.cos(alpha), xp.sin(beta), xp.cos(beta)
    u_a = (sb, -sa * cb, ca_ * cb)
    du_a = ((0.0 * sa, -ca_ * cb, -sa * cb), (cb, sa * sb, -ca_ * sb))
    w0, w1 = qd1, qd2
    ww = w0 * w0 + w1 * w1
    ddu_a = (-sb * w1 * w1, sa * cb * ww + 2 * ca_ * sb * w0 * w1, -ca_ * cb * ww + 2 * sa * sb * w0 * w1)
    vu_a = add(scale(du_a[0], w0), scale(du_a[1], w1))
    # Slider length s(c), c = u_a.z (Eq. 16, minus branch).
    c = u_a[2]
    kk = L6 * L6 - L10 * L10
    D = L10 * L10 * c * c + kk
    rD = sqrt(D)
    s = L10 * c - rD
    s_c = L10 - L10 * L10 * c / rD
    s_cc = -L10 * L10 * kk / (D * rD)
    dc = (-sa * cb, -ca_ * sb)
    cdot = dc[0] * w0 + dc[1] * w1
    cdd = -ca_ * cb * ww + 2 * sa * sb * w0 * w1
    ds = (s_c * dc[0], s_c * dc[1])
    sdot = ds[0] * w0 + ds[1] * w1
    sdd = s_cc * cdot * cdot + s_c * cdd
    # Transverse axis u_t = (l10 e_z - s u_a) / l6 and x_Cn = P_G - l8 u_t.
    u_t = (-s * u_a[0] / L6, -s * u_a[1] / L6, (L10 - s * u_a[2]) / L6)
    du_t = tuple(scale(add(scale(u_a, ds[i]), scale(du_a[i], s)), -1.0 / L6) for i in range(2))
    ddu_t = scale(add(add(scale(u_a, sdd), scale(vu_a, 2 * sdot)), scale(ddu_a, s)), -1.0 / L6)
    x_cn = (-L8 * u_t[0], -L8 * u_t[1], L3 + L10 - L8 * u_t[2])
    j_tr = tuple(scale(du_a[i], -L3) for i in range(2))  # columns
    j_cn = tuple(scale(du_t[i], -L8) for i in range(2))

    # Bodies: (mass, Jacobian columns, second derivative along q').
    bodies = (
        (M_E[0], (scale(du_a[0], C_E1), scale(du_a[1], C_E1)), scale(ddu_a, C_E1)),
        (M_E[1], tuple(add(scale(u_a, ds[i]), scale(du_a[i], s - C_E2)) for i in range(2)),
         add(add(scale(u_a, sdd), scale(vu_a, 2 * sdot)), scale(ddu_a, s - C_E2))),
        (M_E[2], (scale(du_t[0], -C_E3), scale(du_t[1], -C_E3)), scale(ddu_t, -C_E3)),
        (M_E[3], (scale(du_t[0], -C_ET), scale(du_t[1], -C_ET)), scale(ddu_t, -C_ET)),
    )
    m00 = m01 = m11 = c0 = c1 = g0 = g1 = 0.0
    for m, (j0, j1), acc in bodies:
        m00 = m00 + m * dot(j0, j0)
        m01 = m01 + m * dot(j0, j1)
        m11 = m11 + m * dot(j1, j1)
        c0 = c0 + m * dot(j0, acc)
        c1 = c1 + m * dot(j1, acc)
        g0 = g0 + m * GRAVITY * j0[2]
        g1 = g1 + m * GRAVITY * j1[2]
    # The bar's gimbal: T = 1/2 (n(b) a'^2 + Jy b'^2), n = Jx cos^2 b + Jz sin^2 b.
    jb = J_BAR
    n_b = jb[0] * cb * cb + jb[2] * sb * sb
    dn_b = 2 * (jb[2] - jb[0]) * sb * cb
    m00 = m00 + n_b
    m11 = m11 + jb[1]
    c0 = c0 + dn_b * w0 * w1
    c1 = c1 - 0.5 * dn_b * w0 * w0
    # The transverse line's gimbal angles (gamma, delta) = (atan2(-uy, uz), asin(ux)).
    jt = J_TRANS
    rho = u_t[1] * u_t[1] + u_t[2] * u_t[2]
    rr = sqrt(rho)
    vu_t = add(scale(du_t[0], w0), scale(du_t[1], w1))
    phi_g = tuple((u_t[1] * du_t[i][2] - u_t[2] * du_t[i][1]) / rho for i in range(2))
    phi_d = tuple(du_t[i][0] / rr for i in range(2))
    gd = phi_g[0] * w0 + phi_g[1] * w1
    dd = phi_d[0] * w0 + phi_d[1] * w1
    rhod = 2 * (u_t[1] * vu_t[1] + u_t[2] * vu_t[2])
    gdd = (u_t[1] * ddu_t[2] - u_t[2] * ddu_t[1]) / rho - gd * rhod / rho
    ddd = ddu_t[0] / rr - dd * rhod / (2 * rho)
    ux2 = u_t[0] * u_t[0]
    n_t = jt[0] * (1 - ux2) + jt[2] * ux2
    dn_t = 2 * (jt[2] - jt[0]) * u_t[0] * rr  # d n_t / d delta
    qg = n_t * gdd + dn_t * gd * dd
    qdl = jt[1] * ddd - 0.5 * dn_t * gd * gd
    m00 = m00 + n_t * phi_g[0] * phi_g[0] + jt[1] * phi_d[0] * phi_d[0]
    m01 = m01 + n_t * phi_g[0] * phi_g[1] + jt[1] * phi_d[0] * phi_d[1]
    m11 = m11 + n_t * phi_g[1] * phi_g[1] + jt[1] * phi_d[1] * phi_d[1]
    c0 = c0 + phi_g[0] * qg + phi_d[0] * qdl
    c1 = c1 + phi_g[1] * qg + phi_d[1] * qdl

    # Cables (Eqs. 7-10, corrected lower-spring sign, pretension, slack).
    wind = (R_M[0] * q_m1, R_M[1] * q_m2, -R_M[0] * q_m1, -R_M[1] * q_m2)
    lref = (L1, L1, L2, L2)
    tension = []
    f = (0.0, 0.0, 0.0)
    for i, a in enumerate(ANCHORS):
        d = (a[0] - x_tr[0], a[1] - x_tr[1], a[2] - x_tr[2])
        li = sqrt(dot(d, d))
        t = xp.maximum(K_S[i] * (N0[i] + li - lref[i] + wind[i]), 0.0)
        tension.append(t)
        f = add(f, scale(d, t / li))
    # tau_c = M q'' + c + g - J_Tr^T F_Tr; F_Cn = J_Cn (J_Cn^T J_Cn)^-1 tau_c.
    tau0 = m00 * qdd1 + m01 * qdd2 + c0 + g0 - dot(j_tr[0], f)
    tau1 = m01 * qdd1 + m11 * qdd2 + c1 + g1 - dot(j_tr[1], f)
    a00, a01, a11 = dot(j_cn[0], j_cn[0]), dot(j_cn[0], j_cn[1]), dot(j_cn[1], j_cn[1])
    det = a00 * a11 - a01 * a01
    y0 = (a11 * tau0 - a01 * tau1) / det
    y1 = (a00 * tau1 - a01 * tau0) / det
    f_cn = add(scale(j_cn[0], y0), scale(j_cn[1], y1))
    rows = lambda j: (j[0][0], j[1][0], j[0][1], j[1][1], j[0][2], j[1][2])  # noqa: E731
    return (x_tr + (alpha, beta) + x_cn + rows(j_tr) + rows(j_cn) + tuple(tension) + f
            + (m00, m01, m01, m11, c0, c1, g0, g1, tau0, tau1) + f_cn)
