"""Cross-check of uhp's reduced dynamics against an independent MuJoCo model of
the closed-loop mechanism (docs/model.md Secs. 4, 6; tests/python/mujoco_uhp.py builds it).

MuJoCo knows nothing of uhp's equations: five tree coordinates (two gimbals, the
slider, the transverse gimbal) and a `connect` ball joint at P_F. The checks:
kinematics of the loop, M, c + g and g projected from MuJoCo's tree onto
q = (alpha, beta), a 1 s forward simulation under the same forces, and the contact
force uhp's inverse dynamics recovers from MuJoCo's trajectory. Each has a negative
control (a perturbed mass, the other gimbal order, the spin inertia) that must break it.

    pip install -r tests/python/requirements-mujoco.txt
    python -m pytest tests/python/test_mujoco_crosscheck.py -s
"""
from __future__ import annotations

import numpy as np
import pytest

# Imported, not skipped: the project test command installs both, so a missing
# one is a failure, never a silently skipped cross-check.
import mujoco  # noqa: E402
import uhp  # noqa: E402

from mujoco_uhp import ClosedLoop, uhp_rk4  # noqa: E402

# Poses inside the workspace (tilt < 17.77 deg), with pure-alpha, pure-beta and diagonal tilts.
POSES = [(0.0, 0.0), (0.1, 0.05), (-0.2, 0.15), (0.25, 0.0), (0.0, 0.25), (0.2, -0.2), (-0.21, -0.21)]
RATES = [(0.0, 0.0), (0.7, -0.5), (-1.5, 2.0)]

# One scenario for the simulations: a swing under gravity, a cable force and a contact force
# with a component along the unobservable normal.
Q0, QD0 = (0.12, -0.08), (-0.4, 0.6)
F_TR = np.array([8.0, -5.0, 3.0])
F_CN = np.array([-6.0, 4.0, -10.0])
DURATION = 1.0


def _rel(a, b) -> float:
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / max(np.max(np.abs(b)), 1e-300))


@pytest.fixture(scope="module")
def params():
    return uhp.Params()


@pytest.fixture(scope="module")
def loop(params):
    return ClosedLoop(params)


@pytest.fixture(scope="module")
def mujoco_run(loop):
    return loop.simulate(Q0, QD0, F_TR, F_CN, DURATION, every=10)


@pytest.fixture(scope="module")
def uhp_run(params):
    return uhp_rk4(uhp, params, Q0, QD0, F_TR, F_CN, DURATION, dt=1e-4, every=10)


def test_loop_kinematics_match_pose(params, loop):
    """Newton on MuJoCo's connect residual gives uhp's d1, (gamma, delta), x_Cn, J_Tr, J_Cn."""
    worst = 0.0
    for q in POSES:
        loop.set_state(q, (0.0, 0.0))
        pose, ok = uhp.pose(params, q)
        assert ok
        q5 = loop.qpos5()
        _, _, _, j_tr, j_cn = loop.reduced_terms(q, (0.0, 0.0))
        errs = [
            abs(q5[2] - pose["d1"]),
            np.max(np.abs(q5[3:] - pose["gamma_delta"])),
            np.max(np.abs(loop.data.site_xpos[loop.s_cn] - pose["x_cn"])),
            np.max(np.abs(j_tr - pose["j_tr"])),
            np.max(np.abs(j_cn - pose["j_cn"])),
        ]
        worst = max(worst, *errs)
    print(f"\nloop kinematics: max |MuJoCo - uhp.pose| = {worst:.1e}")
    assert worst < 1e-12


def test_mass_matrix_and_bias(params, loop):
    """M, c + g and g projected from MuJoCo's tree (mj_fullM, RNE bias, loop Jacobian
    and its derivative) equal uhp.mass_matrix / coriolis / gravity."""
    worst_m = worst_cg = worst_g = 0.0
    for q in POSES:
        m_u, ok = uhp.mass_matrix(params, q)
        g_u, _ = uhp.gravity(params, q)
        assert ok
        for qd in RATES:
            c_u, ok = uhp.coriolis(params, q, qd)
            assert ok
            m_mj, cg_mj, g_mj, _, _ = loop.reduced_terms(q, qd)
            worst_m = max(worst_m, _rel(m_mj, m_u))
            worst_cg = max(worst_cg, np.max(np.abs(cg_mj - (c_u + g_u))))
            worst_g = max(worst_g, np.max(np.abs(g_mj - g_u)))
    print(f"\nM: max rel. diff {worst_m:.1e}; c + g: max abs diff {worst_cg:.1e} N m; g: {worst_g:.1e} N m")
    assert worst_m < 1e-12
    assert worst_cg < 1e-10
    assert worst_g < 1e-10


@pytest.mark.parametrize(
    "variant, options",
    [
        ("m_E2 +5 %", {"mass": ("m_e2", 1.05)}),
        ("gimbals Ry then Rx", {"gimbal_order": "yx"}),
        ("spin inertia of E3 x2", {"spin": ("i_e3", 2.0)}),
        ("spin inertia of E1 x2", {"spin": ("i_e1", 2.0)}),
    ],
)
def test_mass_matrix_negative_controls(params, variant, options):
    """A MuJoCo model that differs from docs/model.md in one place disagrees with uhp.
    The spin inertias (Table 1's y, about the element's long axis) are what departure D3
    decides: doubling one must show at a beta tilt."""
    p = params
    if "mass" in options:
        key, f = options["mass"]
        p = params.replace(**{key: getattr(params, key) * f})
    if "spin" in options:
        key, f = options["spin"]
        i = dict(getattr(params, key))
        i["y"] *= f
        i["x"] = max(i["x"], i["y"])  # keep the triangle inequality
        i["z"] = max(i["z"], i["y"])
        p = params.replace(**{key: i})
    other = ClosedLoop(p, gimbal_order=options.get("gimbal_order", "xy"))
    worst = 0.0
    for q in POSES[1:]:
        m_u, _ = uhp.mass_matrix(params, q)
        m_mj, cg_mj, _, _, _ = other.reduced_terms(q, (0.7, -0.5))
        worst = max(worst, _rel(m_mj, m_u))
    print(f"\n{variant}: M differs by up to {worst:.1e} (relative)")
    # The agreement test holds M to 1e-12; a change a million times that must show.
    # (E1's spin inertia, 0.49e-3 kg m^2, is the smallest term: doubling it moves M by 1e-5.)
    assert worst > 1e-6


def test_forward_simulation_agrees(params, mujoco_run, uhp_run):
    """MuJoCo's constrained simulation (RK4, 1e-4 s) and uhp.forward_dynamics under RK4
    at 1e-4 s, 1 s from the same state under the same forces."""
    r, u = mujoco_run, uhp_run
    assert np.allclose(r["t"], u["t"])
    tilt = np.degrees(np.max(uhp.tilt(u["q"])))
    dq = np.max(np.abs(r["q"] - u["q"]))
    dqd = np.max(np.abs(r["qd"] - u["qd"]))
    dx = np.max(np.abs(r["x_cn"] - u["x_cn"]))
    span = np.max(np.ptp(u["q"], axis=0))
    print(f"\nforward 1 s (tilt up to {tilt:.1f} deg, q range {span:.2f} rad): max |dq| {dq:.1e} rad, "
          f"|dq'| {dqd:.1e} rad/s, |dx_Cn| {dx:.1e} m, loop residual {np.max(r['loop']):.1e} m")
    assert span > 0.1  # the run really moves
    assert dq < 1e-7
    assert dx < 1e-7
    assert dqd < 1e-5
    assert np.max(r["loop"]) < 1e-8


def test_forward_simulation_negative_control(params, uhp_run):
    """The same run on MuJoCo with E3 5 % heavier leaves uhp's trajectory."""
    heavy = ClosedLoop(params.replace(m_e3=params.m_e3 * 1.05))
    r = heavy.simulate(Q0, QD0, F_TR, F_CN, DURATION, every=10)
    dq = np.max(np.abs(r["q"] - uhp_run["q"]))
    print(f"\nm_E3 +5 %: max |dq| {dq:.1e} rad")
    assert dq > 1e-4


# MuJoCo's loop constraint is soft: its impedance is at most 0.9999, so the solver's
# qacc carries a regularisation error of about (1 - d)/d = 1e-4 of the constraint's share
# of the acceleration, largest at a freshly set state (t = 0) before the constraint's
# reference acceleration has settled. The test measures that floor from MuJoCo alone
# (its solver's q'' against the hard-constraint q'' projected from its own tree) and
# allows twice its force equivalent; the median must be far below it.
F_TOL_MEDIAN = 1e-4


def _solver_floor(loop) -> float:
    """|F_Cn| equivalent of MuJoCo's soft-constraint error in q'' at the start state (N)."""
    m, cg, _, j_tr, j_cn = loop.reduced_terms(Q0, QD0)
    qdd_hard = np.linalg.solve(m, j_tr.T @ F_TR + j_cn.T @ F_CN - cg)
    previous = mujoco.get_mjcb_passive()
    loop.f_tr, loop.f_cn = F_TR.copy(), F_CN.copy()
    mujoco.set_mjcb_passive(loop._passive)
    try:
        loop.set_state(Q0, QD0)
        qdd_soft = loop.qacc5()[:2]
    finally:
        mujoco.set_mjcb_passive(previous)
    dtau = m @ (qdd_soft - qdd_hard)
    return float(np.linalg.norm(j_cn @ np.linalg.solve(j_cn.T @ j_cn, dtau)))


def _recovered_error(p_model, r):
    n = len(r["t"])
    f_tr = np.tile(F_TR, (n, 1))
    tau_c, ok = uhp.inverse_dynamics(p_model, r["q"], r["qd"], r["qdd"], f_tr)
    assert np.all(ok)
    pose, ok = uhp.pose(p_model, r["q"])
    assert np.all(ok)
    f_est, _normal, ok = uhp.contact_force_min_norm(pose["j_cn"], tau_c)
    assert np.all(ok)
    f_obs, ok = uhp.f_cn_observable(pose["j_cn"], np.tile(F_CN, (n, 1)))
    assert np.all(ok)
    err = np.linalg.norm(f_est - f_obs, axis=1)
    return err, np.linalg.norm(f_obs, axis=1)


def test_inverse_dynamics_recovers_contact_force(params, loop, mujoco_run):
    """tau_c from uhp.inverse_dynamics on MuJoCo's (q, q', q'') -> minimum-norm F_Cn
    equals the observable part of the applied F_Cn."""
    err, f_obs = _recovered_error(params, mujoco_run)
    floor = _solver_floor(loop)
    print(f"\nrecovered F_Cn vs observable part of the applied one ({f_obs.min():.2f}-{f_obs.max():.2f} N): "
          f"max {err.max():.1e} N (MuJoCo's soft-constraint floor {floor:.1e} N), "
          f"median {np.median(err):.1e} N, after 1 ms {err[1:].max():.1e} N")
    assert floor < 5e-3  # the solver settings keep the constraint stiff
    assert err.max() <= 2 * floor
    assert np.median(err) < F_TOL_MEDIAN


def test_inverse_dynamics_negative_control(mujoco_run, params):
    """uhp with E2 5 % heavier than the MuJoCo mechanism misreads the force."""
    err, _ = _recovered_error(params.replace(m_e2=params.m_e2 * 1.05), mujoco_run)
    print(f"\nuhp with m_E2 +5 %: recovered F_Cn off by up to {err.max():.2f} N")
    assert np.median(err) > 0.01
