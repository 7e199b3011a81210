"""An independent MuJoCo model of the UHP wrist-mode closed loop (docs/model.md Secs. 4, 6).

Built from the mechanism, not from uhp's reduced equations: a bar on a gimbal at
P_E (hinge x, then hinge y: R_a = Rx(alpha) Ry(beta)), the slider E2 on a slide
joint along the bar, the transverse line on a gimbal at P_G (Rx(gamma) Ry(delta))
carrying E3 and ET, and the loop closed at P_F by a `connect` equality (a ball
joint: three translations tied, every rotation free, departure D3 of docs/model.md Sec. 11).
MuJoCo has five coordinates (alpha, beta, d1, gamma, delta) and three constraint
rows; every number comes from uhp.Params, nothing is copied here.

`gimbal_order="yx"` lists the hinges the other way round (Ry then Rx), a different
model that the tests use to show that the comparison can fail.
"""
from __future__ import annotations

from typing import Optional

import mujoco
import numpy as np

JOINTS = ("alpha", "beta", "d1", "gamma", "delta")
INDEP = [0, 1]  # qpos/qvel index of alpha, beta
DEP = [2, 3, 4]  # d1, gamma, delta


def _gimbal_diag(inertia: dict) -> str:
    # Table 1 has the element's long axis as y; in the gimbal frame it is z.
    return f"{inertia['x']!r} {inertia['z']!r} {inertia['y']!r}"


def _hinges(prefix_x: str, prefix_y: str, order: str) -> str:
    jx = f'<joint name="{prefix_x}" type="hinge" axis="1 0 0"/>'
    jy = f'<joint name="{prefix_y}" type="hinge" axis="0 1 0"/>'
    if order == "xy":
        return jx + jy
    if order == "yx":
        return jy + jx
    raise ValueError(f"gimbal_order must be 'xy' or 'yx', not {order!r}")


def build_mjcf(
    params,
    *,
    gimbal_order: str = "xy",
    timestep: float = 1e-4,
    integrator: str = "RK4",
    solref: str = "0.001 1",
    solimp: str = "0.9999 0.9999 0.001 0.5 2",
) -> str:
    """The MJCF text of the closed loop for `params` (a uhp.Params)."""
    p = params.to_dict()
    l3, l4, l6, l8, l10 = p["l3"], p["l4"], p["l6"], p["l8"], p["l10"]
    h = _hinges
    return f"""
<mujoco model="uhp_wrist_closed_loop">
  <compiler angle="radian" autolimits="false"/>
  <option timestep="{timestep!r}" integrator="{integrator}" gravity="0 0 {-p['gravity']!r}"
          solver="Newton" iterations="200" tolerance="1e-15" ls_iterations="100" jacobian="dense">
    <flag contact="disable" refsafe="disable" warmstart="enable"/>
  </option>
  <default><joint damping="0" armature="0" frictionloss="0" stiffness="0" limited="false"/></default>
  <worldbody>
    <body name="bar" pos="0 0 {l3!r}">
      {h("alpha", "beta", gimbal_order)}
      <inertial pos="0 0 {p['c_e1']!r}" mass="{p['m_e1']!r}" diaginertia="{_gimbal_diag(p['i_e1'])}"/>
      <site name="p_tr" pos="0 0 {-l3!r}"/>
      <body name="slider">
        <joint name="d1" type="slide" axis="0 0 1"/>
        <inertial pos="0 0 {l4 - p['c_e2']!r}" mass="{p['m_e2']!r}" diaginertia="{_gimbal_diag(p['i_e2'])}"/>
        <site name="p_f_slider" pos="0 0 {l4!r}"/>
      </body>
    </body>
    <body name="transverse" pos="0 0 {l3 + l10!r}">
      {h("gamma", "delta", gimbal_order)}
      <inertial pos="0 0 {-p['c_e3']!r}" mass="{p['m_e3']!r}" diaginertia="{_gimbal_diag(p['i_e3'])}"/>
      <site name="p_f_transverse" pos="0 0 {-l6!r}"/>
      <site name="p_cn" pos="0 0 {-l8!r}"/>
      <body name="et">
        <inertial pos="0 0 {-p['c_et']!r}" mass="{p['m_et']!r}" diaginertia="{_gimbal_diag(p['i_et'])}"/>
      </body>
    </body>
  </worldbody>
  <equality>
    <connect name="ball_p_f" site1="p_f_slider" site2="p_f_transverse" solref="{solref}" solimp="{solimp}"/>
  </equality>
</mujoco>
"""


class ClosedLoop:
    """The MuJoCo model plus what the tests need: a consistent state from (q, q'),
    the loop's tangent map, reduced M / c / g, and simulation under world-fixed
    forces F_Tr at P_Tr (on the bar) and F_Cn at P_Cn (on the transverse line)."""

    def __init__(self, params, **mjcf_options):
        self.xml = build_mjcf(params, **mjcf_options)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.nv = m.nv
        self.qadr = [m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)] for n in JOINTS]
        self.vadr = [m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)] for n in JOINTS]
        sid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, n)
        self.s_top, self.s_pf, self.s_tr, self.s_cn = (
            sid("p_f_slider"), sid("p_f_transverse"), sid("p_tr"), sid("p_cn"))
        self.b_slider = m.site_bodyid[self.s_top]
        self.b_trans = m.site_bodyid[self.s_pf]
        self.f_tr = np.zeros(3)
        self.f_cn = np.zeros(3)
        self._jp = np.zeros((3, self.nv))

    # --- coordinates in the order of JOINTS --------------------------------------
    def qpos5(self, d=None) -> np.ndarray:
        d = self.data if d is None else d
        return d.qpos[self.qadr].copy()

    def qvel5(self, d=None) -> np.ndarray:
        d = self.data if d is None else d
        return d.qvel[self.vadr].copy()

    def qacc5(self, d=None) -> np.ndarray:
        d = self.data if d is None else d
        return d.qacc[self.vadr].copy()

    def _site_jac(self, site: int) -> np.ndarray:
        jp = np.zeros((3, self.nv))
        mujoco.mj_jacSite(self.model, self.data, jp, None, site)
        return jp[:, self.vadr]

    def loop_residual(self) -> np.ndarray:
        """P_F on the slider minus P_F on the transverse line (m)."""
        return self.data.site_xpos[self.s_top] - self.data.site_xpos[self.s_pf]

    def loop_jacobian(self) -> np.ndarray:
        """d(loop_residual)/d(qvel5), 3x5."""
        return self._site_jac(self.s_top) - self._site_jac(self.s_pf)

    def tangent(self) -> np.ndarray:
        """T (5x2): q5' = T q' on the loop (the loop Jacobian's null space, alpha/beta rows = I)."""
        jc = self.loop_jacobian()
        t = np.zeros((5, 2))
        t[INDEP] = np.eye(2)
        t[DEP] = -np.linalg.solve(jc[:, DEP], jc[:, INDEP])
        return t

    def set_state(self, q, qd, tol: float = 1e-14) -> None:
        """Put the mechanism at (alpha, beta) = q, rates qd, with d1, gamma, delta
        solved from the loop closure (Newton on the connect residual)."""
        m, d = self.model, self.data
        d.qpos[:] = 0.0
        d.qvel[:] = 0.0
        d.qpos[self.qadr[0]], d.qpos[self.qadr[1]] = q
        for _ in range(50):
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            r = self.loop_residual()
            if np.max(np.abs(r)) < tol:
                break
            jc = self.loop_jacobian()
            dq = np.linalg.solve(jc[:, DEP], -r)
            for k, j in enumerate(DEP):
                d.qpos[self.qadr[j]] += dq[k]
        else:
            raise RuntimeError(f"loop closure did not converge at q={q}: residual {r}")
        qv = self.tangent() @ np.asarray(qd, float)
        d.qvel[self.vadr] = qv
        d.time = 0.0
        mujoco.mj_forward(m, d)

    # --- reduced dynamics from MuJoCo's tree quantities ------------------------------
    def reduced_terms(self, q, qd):
        """(M, c + g, g, J_Tr, J_Cn) in q = (alpha, beta), projected from MuJoCo's
        5x5 tree mass matrix (mj_fullM), its bias forces (RNE, qfrc_bias) and the
        loop Jacobian: T^T (M5 (T q'' + s) + b5) = T^T Q5, s from J_c q5'' + J_c' q5' = 0."""
        m, d = self.model, self.data
        self.set_state(q, qd)
        t = self.tangent()
        m_full = np.zeros((self.nv, self.nv))
        mujoco.mj_fullM(m, d, m_full)
        m5 = m_full[np.ix_(self.vadr, self.vadr)]
        bias5 = d.qfrc_bias[self.vadr].copy()
        qv = self.qvel5()
        jd = np.zeros((3, self.nv))
        jd_top = np.zeros((3, self.nv))
        mujoco.mj_jacDot(m, d, jd_top, None, d.site_xpos[self.s_top], self.b_slider)
        mujoco.mj_jacDot(m, d, jd, None, d.site_xpos[self.s_pf], self.b_trans)
        jdot_qv = (jd_top - jd)[:, self.vadr] @ qv
        jc = self.loop_jacobian()
        s = np.zeros(5)
        s[DEP] = -np.linalg.solve(jc[:, DEP], jdot_qv)
        m_red = t.T @ m5 @ t
        cg_red = t.T @ (m5 @ s + bias5)
        j_tr = self._site_jac(self.s_tr) @ t
        j_cn = self._site_jac(self.s_cn) @ t
        # gravity alone: the same pose at rest
        self.set_state(q, [0.0, 0.0])
        g_red = t.T @ self.data.qfrc_bias[self.vadr]
        return m_red, cg_red, g_red, j_tr, j_cn

    # --- simulation ----------------------------------------------------------------
    def _passive(self, m, d) -> None:
        # World-fixed forces at body points, re-evaluated at every integrator stage.
        for site, f in ((self.s_tr, self.f_tr), (self.s_cn, self.f_cn)):
            self._jp[:] = 0.0
            mujoco.mj_jacSite(m, d, self._jp, None, site)
            d.qfrc_passive[:] += self._jp.T @ f

    def simulate(self, q0, qd0, f_tr, f_cn, duration: float, every: int = 1) -> dict:
        """Integrate MuJoCo's constrained dynamics under constant world forces.
        Returns t, q, qd, qdd (of alpha, beta), x_cn and the loop residual, every
        `every` steps (qdd from mj_forward at the recorded state)."""
        m, d = self.model, self.data
        self.f_tr = np.asarray(f_tr, float).copy()
        self.f_cn = np.asarray(f_cn, float).copy()
        previous = mujoco.get_mjcb_passive()
        mujoco.set_mjcb_passive(self._passive)
        try:
            self.set_state(q0, qd0)
            n = int(round(duration / m.opt.timestep))
            rec = {k: [] for k in ("t", "q", "qd", "qdd", "x_cn", "loop")}

            def record():
                mujoco.mj_forward(m, d)
                rec["t"].append(d.time)
                rec["q"].append(self.qpos5()[INDEP])
                rec["qd"].append(self.qvel5()[INDEP])
                rec["qdd"].append(self.qacc5()[INDEP])
                rec["x_cn"].append(d.site_xpos[self.s_cn].copy())
                rec["loop"].append(np.linalg.norm(self.loop_residual()))

            record()
            for i in range(1, n + 1):
                mujoco.mj_step(m, d)
                if i % every == 0:
                    record()
        finally:
            mujoco.set_mjcb_passive(previous)
        return {k: np.asarray(v) for k, v in rec.items()}


def uhp_rk4(uhp, params, q0, qd0, f_tr, f_cn, duration: float, dt: float = 1e-4,
            every: int = 1) -> dict:
    """uhp's reduced model integrated with classic RK4 (uhp.forward_dynamics per stage)."""
    def acc(q, qd):
        a, ok = uhp.forward_dynamics(params, q, qd, f_tr, f_cn)
        if not ok:
            raise RuntimeError(f"uhp.forward_dynamics refused q={q}")
        return np.asarray(a)

    q, qd = np.asarray(q0, float), np.asarray(qd0, float)
    n = int(round(duration / dt))
    ts, qs, qds = [0.0], [q.copy()], [qd.copy()]
    for i in range(1, n + 1):
        k1q, k1v = qd, acc(q, qd)
        k2q, k2v = qd + 0.5 * dt * k1v, acc(q + 0.5 * dt * k1q, qd + 0.5 * dt * k1v)
        k3q, k3v = qd + 0.5 * dt * k2v, acc(q + 0.5 * dt * k2q, qd + 0.5 * dt * k2v)
        k4q, k4v = qd + dt * k3v, acc(q + dt * k3q, qd + dt * k3v)
        q = q + dt / 6.0 * (k1q + 2 * k2q + 2 * k3q + k4q)
        qd = qd + dt / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
        if i % every == 0:
            ts.append(i * dt)
            qs.append(q.copy())
            qds.append(qd.copy())
    q_arr = np.asarray(qs)
    x_cn, ok = uhp.x_cn_from_q(params, q_arr)
    if not np.all(ok):
        raise RuntimeError("uhp trajectory left the workspace")
    return {"t": np.asarray(ts), "q": q_arr, "qd": np.asarray(qds), "x_cn": np.asarray(x_cn)}
