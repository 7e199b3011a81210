"""uhp model functions against the Rust crates (bit for bit), scalar and
batch paths, closed forms, Params, and the bad-input errors."""
from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

import uhp

P = uhp.Params()

# Python output names of the functions returning a dict (order of the Rust struct).
POSE_FIELDS = ["q", "x_tr", "d1", "p_f", "x_cn", "gamma_delta", "j_tr", "j_cn", "tilt", "near_singular"]
TERMS_FIELDS = [
    "q", "qd", "x_tr", "x_cn", "x_cn_dot", "j_tr", "j_cn", "d1", "gamma_delta", "m", "m_dot",
    "c", "g", "dt_dq", "kinetic", "potential", "tilt", "near_singular", "observer_beta", "momentum",
]
CONTACT_FIELDS = [
    "x_tr", "q", "x_cn", "j_tr", "j_cn", "elongation", "tension", "slack", "f_tr", "m", "c", "g",
    "tau_c", "f_cn", "normal", "near_singular",
]
DICT_FIELDS = {"pose": POSE_FIELDS, "dynamics_terms": TERMS_FIELDS, "contact_force_estimate": CONTACT_FIELDS}
# Functions without a Params argument.
NO_PARAMS = {"inclinometer_from_q", "q_from_inclinometer", "tilt", "contact_force_min_norm",
             "f_tr_tangent", "f_cn_observable"}
# Argument shapes of one sample.
SHAPES = {"j_tr": (3, 2), "j_cn": (3, 2)}


def _arr(rows, shape=None):
    a = np.array([[np.nan if v is None else v for v in r] for r in rows], dtype=np.float64)
    return a if shape is None else a.reshape((len(a),) + shape)


def _inputs(ref, names):
    return [_arr(ref["inputs"][n], SHAPES.get(n)) for n in names]


def _call(name, args):
    f = getattr(uhp, name)
    return f(*args) if name in NO_PARAMS else f(P, *args)


def _flatten(name, result):
    """(outputs as a list of flat (N, w) arrays, ok mask or None)."""
    fallible = name not in {
        "cable_lengths", "cable_directions", "spring_elongation", "sea_inverse_kinematics",
        "x_tr_from_q", "inclinometer_from_q", "tilt", "tensions", "transmission_force",
        "spring_torques", "motor_torque", "spring_torque_from_motor",
    }
    if name in DICT_FIELDS:
        d, ok = result
        fields = DICT_FIELDS[name]
        assert list(d.keys()) == fields
        outs = [d[k] for k in fields]
    elif fallible:
        *outs, ok = result
    else:
        outs = list(result) if isinstance(result, tuple) else [result]
        ok = None
    return outs, ok


def _same(got, want):
    """Bit-for-bit equality; a boolean output is False where the row failed."""
    got = np.asarray(got)
    if got.dtype == np.bool_:
        want = np.where(np.isnan(want), 0.0, want)
    np.testing.assert_array_equal(got.astype(np.float64).reshape(want.shape), want)


def _function_names(ref):
    return sorted(ref["functions"].keys())


def test_every_binding_has_a_reference(uhp_rust_reference):
    names = set(_function_names(uhp_rust_reference))
    public = {n for n in uhp.__all__ if callable(getattr(uhp, n)) and n[0].islower()}
    helpers = {"flag_names", "to_dataframe", "decode", "run", "play", "read_mcap", "load_config", "identify",
               "set_num_threads", "get_num_threads", "example_config"}
    assert public - helpers == names


def test_params_match_rust_defaults(uhp_rust_reference):
    assert P.to_dict() == uhp_rust_reference["params"]


@pytest.mark.parametrize("name", [
    "cable_lengths", "cable_directions", "spring_elongation", "sea_forward_kinematics",
    "sea_inverse_kinematics", "x_tr_from_q", "q_from_x_tr", "slider_d1", "x_cn_from_x_tr",
    "jacobian_x", "x_cn_from_q", "contact_velocity", "inclinometer_from_q", "q_from_inclinometer",
    "tilt", "pose", "tensions", "transmission_force", "spring_torques", "motor_torque",
    "spring_torque_from_motor", "elongation_from_motor_torque", "mass_matrix",
    "mass_matrix_derivative", "coriolis", "coriolis_matrix", "gravity", "kinetic_energy",
    "potential_energy", "inverse_dynamics", "forward_dynamics", "contact_force_min_norm",
    "f_tr_tangent", "f_cn_observable", "f_tr_tangent_from_contact", "dynamics_terms",
    "contact_force_estimate",
])
def test_batch_and_scalar_equal_rust(uhp_rust_reference, name):
    case = uhp_rust_reference["functions"][name]
    args = _inputs(uhp_rust_reference, case["args"])
    n = len(args[0])
    expected = [_arr(o) for o in case["outputs"]]

    outs, ok = _flatten(name, _call(name, args))
    assert len(outs) == len(expected)
    for got, want in zip(outs, expected):
        assert np.shape(got)[0] == n
        _same(got, want)
    if case["ok"] is None:
        assert ok is None
    else:
        np.testing.assert_array_equal(ok, np.array(case["ok"]))
        assert ok.dtype == np.bool_
        if name not in ("q_from_inclinometer", "elongation_from_motor_torque"):  # fail only on NaN
            assert 0 < ok.sum() < n, "the reference inputs exercise both outcomes"

    for i in range(n):
        souts, sok = _flatten(name, _call(name, [a[i] for a in args]))
        for got, want in zip(souts, expected):
            _same(got, want[i])
        if case["ok"] is not None:
            assert sok is case["ok"][i]


def test_scalar_shapes_and_types():
    x, ok = uhp.x_cn_from_q(P, [0.0, 0.0])
    assert x.shape == (3,) and ok is True
    d1, ok = uhp.slider_d1(P, [0.0, 0.0, 0.0])
    assert isinstance(d1, float) and ok is True
    assert isinstance(uhp.tilt([0.1, 0.2]), float)
    t, slack = uhp.tensions(P, [0.0, 0.0, -0.05, 0.0])
    assert t.shape == (4,) and slack.dtype == np.bool_ and slack.tolist() == [False, False, True, False]
    pose, ok = uhp.pose(P, [0.05, 0.02])
    assert pose["j_cn"].shape == (3, 2) and isinstance(pose["near_singular"], bool)
    m, ok = uhp.mass_matrix(P, np.zeros((5, 2)))
    assert m.shape == (5, 2, 2) and ok.shape == (5,)
    dm, ok = uhp.mass_matrix_derivative(P, [0.1, 0.1])
    assert dm.shape == (2, 2, 2)
    u = uhp.cable_directions(P, np.zeros((2, 3)))
    assert u.shape == (2, 4, 3)


def test_one_sample_broadcasts_against_a_batch():
    q = np.array([[0.0, 0.0], [0.1, -0.05], [0.2, 0.1]])
    f_tr = np.array([3.0, -2.0, 1.0])
    tau, ok = uhp.inverse_dynamics(P, q, np.zeros(2), np.zeros(2), f_tr)
    tau_b, ok_b = uhp.inverse_dynamics(P, q, np.zeros((3, 2)), np.zeros((3, 2)), np.tile(f_tr, (3, 1)))
    np.testing.assert_array_equal(tau, tau_b)
    np.testing.assert_array_equal(ok, ok_b)


def test_integer_and_strided_inputs_are_converted():
    q = np.array([[0.0, 0.0], [0.1, -0.05], [0.2, 0.1], [0.05, 0.05]])
    want, _ = uhp.x_cn_from_q(P, q)
    got, _ = uhp.x_cn_from_q(P, np.asfortranarray(q))
    np.testing.assert_array_equal(got, want)
    wide = np.zeros((4, 4))
    wide[:, ::2] = q
    got, _ = uhp.x_cn_from_q(P, wide[:, ::2])
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(uhp.cable_lengths(P, [0, 0, 0]), uhp.cable_lengths(P, [0.0, 0.0, 0.0]))
    np.testing.assert_array_equal(uhp.tilt(np.float32([0.25, 0.0])), uhp.tilt([float(np.float32(0.25)), 0.0]))


def test_strided_batches_equal_contiguous(uhp_rust_reference):
    """Columns of a wider array, reversed rows, Fortran order and a strided
    (N, 3, 2) batch are read as their values (uhp-py reads the strides
    itself for one and two dimensions), bit for bit the contiguous call."""
    ref = uhp_rust_reference
    args = _inputs(ref, ["q_m", "d_ab", "qd", "qdd"])
    want, ok = uhp.contact_force_estimate(P, *args)
    wide = np.concatenate(args, axis=1)
    cols = [wide[:, 0:2], wide[:, 2:4], wide[:, 4:6], wide[:, 6:8]]
    assert not any(c.flags.c_contiguous for c in cols)
    got, ok_c = uhp.contact_force_estimate(P, *cols)
    np.testing.assert_array_equal(ok_c, ok)
    for k in CONTACT_FIELDS:
        np.testing.assert_array_equal(got[k], want[k])
    rev, ok_r = uhp.contact_force_estimate(P, *[a[::-1] for a in args])
    np.testing.assert_array_equal(ok_r, ok[::-1])
    np.testing.assert_array_equal(rev["f_cn"], want["f_cn"][::-1])
    fort, _ = uhp.contact_force_estimate(P, *[np.asfortranarray(a) for a in args])
    np.testing.assert_array_equal(fort["tau_c"], want["tau_c"])
    # Three dimensions, strided: through numpy's copy.
    j = want["j_cn"][ok]
    tau = want["tau_c"][ok]
    f_want, n_want, _ = uhp.contact_force_min_norm(j, tau)
    j_wide = np.zeros((j.shape[0], 3, 4))
    j_wide[:, :, ::2] = j
    f_got, n_got, _ = uhp.contact_force_min_norm(j_wide[:, :, ::2], tau)
    np.testing.assert_array_equal(f_got, f_want)
    np.testing.assert_array_equal(n_got, n_want)
    # Unaligned and odd byte strides (a packed record of a byte and f8 pairs).
    rec = np.zeros(len(args[0]), dtype=np.dtype([("flag", "u1"), ("v", "f8", (2,))], align=False))
    assert rec.dtype.itemsize == 17
    rec["v"] = args[0]
    un, ok_u = uhp.contact_force_estimate(P, rec["v"], *args[1:])
    np.testing.assert_array_equal(ok_u, ok)
    np.testing.assert_array_equal(un["f_cn"], want["f_cn"])
    # A NaN in a strided column names its sample.
    bad = wide.copy()
    bad[7, 3] = np.nan
    with pytest.raises(ValueError, match="`d_ab`: sample 7 contains NaN"):
        uhp.contact_force_estimate(P, bad[:, 0:2], bad[:, 2:4], bad[:, 4:6], bad[:, 6:8])
    # In argument order, not sample order; a single sample has no index.
    bad[5, 7] = np.inf
    bad[9, 0] = np.nan
    with pytest.raises(ValueError, match="`q_m`: sample 9 contains NaN"):
        uhp.contact_force_estimate(P, bad[:, 0:2], bad[:, 2:4], bad[:, 4:6], bad[:, 6:8])
    with pytest.raises(ValueError, match="`qdd`: sample 5 contains an infinite value"):
        uhp.contact_force_estimate(P, *cols[:3], bad[:, 6:8])
    with pytest.raises(ValueError, match="`qd`: contains an infinite value"):
        uhp.contact_force_estimate(P, *cols[:2], [0.0, np.inf], cols[3])


def test_closed_forms():
    # Equilibrium: cable lengths are the anchor distances, x_Cn = (0, 0, 0.574).
    np.testing.assert_array_equal(uhp.cable_lengths(P, [0.0, 0.0, 0.0]), [P.l1, P.l1, P.l2, P.l2])
    x, ok = uhp.x_cn_from_q(P, [0.0, 0.0])
    assert ok and np.allclose(x, [0.0, 0.0, 0.574], atol=1e-15, rtol=0)
    # x_Tr = (-l3 sin b, l3 sin a cos b, l3 (1 - cos a cos b)).
    rng = np.random.default_rng(1)
    q = rng.uniform(-0.2, 0.2, (50, 2))
    a, b = q[:, 0], q[:, 1]
    want = np.stack([-P.l3 * np.sin(b), P.l3 * np.sin(a) * np.cos(b), P.l3 * (1 - np.cos(a) * np.cos(b))], axis=1)
    np.testing.assert_allclose(uhp.x_tr_from_q(P, q), want, rtol=0, atol=1e-15)
    # Inclinometer: roll = atan2(sin a, cos a cos b), pitch = asin(cos a sin b), and back.
    rp = uhp.inclinometer_from_q(q)
    np.testing.assert_allclose(rp[:, 0], np.arctan2(np.sin(a), np.cos(a) * np.cos(b)), rtol=0, atol=1e-15)
    np.testing.assert_allclose(rp[:, 1], np.arcsin(np.cos(a) * np.sin(b)), rtol=0, atol=1e-15)
    back, ok = uhp.q_from_inclinometer(rp)
    assert ok.all()
    np.testing.assert_allclose(back, q, rtol=0, atol=1e-14)
    # Tilt = acos(cos a cos b).
    np.testing.assert_allclose(uhp.tilt(q), np.arccos(np.cos(a) * np.cos(b)), rtol=0, atol=1e-12)
    # Tensions T = k (n0 + d), zero and flagged when slack; spring torques r (T_A - T_C).
    d = np.array([[0.01, -0.02, -0.031, 0.0]])
    t, slack = uhp.tensions(P, d)
    np.testing.assert_allclose(t, [[4000 * 0.04, 4000 * 0.01, 0.0, 4000 * 0.03]], rtol=1e-15)
    assert slack.tolist() == [[False, False, True, False]]
    np.testing.assert_allclose(uhp.spring_torques(P, t), [[0.047 * 160.0, 0.047 * (40.0 - 120.0)]], rtol=1e-14)
    # The SEA kinematics invert each other inside the workspace.
    x_tr = uhp.x_tr_from_q(P, q)
    q_m = rng.uniform(-1, 1, (50, 2))
    x_back, ok = uhp.sea_forward_kinematics(P, q_m, uhp.sea_inverse_kinematics(P, x_tr, q_m))
    assert ok.all()
    np.testing.assert_allclose(x_back, x_tr, rtol=0, atol=1e-12)
    # The workspace edge: 17.77 deg, 8.58 mm.
    assert math.isclose(math.degrees(P.max_tilt()), 17.77, abs_tol=0.01)
    assert math.isclose(P.max_z_tr(), 8.58e-3, abs_tol=1e-5)
    # Inverse then forward dynamics give back q''.
    qd = rng.uniform(-1, 1, (50, 2))
    qdd = rng.uniform(-10, 10, (50, 2))
    f_tr = rng.uniform(-50, 50, (50, 3))
    tau_c, ok = uhp.inverse_dynamics(P, q, qd, qdd, f_tr)
    pose, _ = uhp.pose(P, q)
    f_cn, normal, ok2 = uhp.contact_force_min_norm(pose["j_cn"], tau_c)
    qdd_back, ok3 = uhp.forward_dynamics(P, q, qd, f_tr, f_cn)
    assert ok.all() and ok2.all() and ok3.all()
    np.testing.assert_allclose(qdd_back, qdd, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(np.einsum("nij,ni->nj", pose["j_cn"], normal), 0.0, atol=1e-14)


def test_out_of_workspace_rows_are_masked_not_raised():
    q = np.array([[0.0, 0.0], [0.4, 0.0], [0.1, 0.1]])
    x, ok = uhp.x_cn_from_q(P, q)
    assert ok.tolist() == [True, False, True]
    assert np.isnan(x[1]).all() and np.isfinite(x[[0, 2]]).all()
    x, ok = uhp.x_cn_from_q(P, [0.4, 0.0])
    assert ok is False and np.isnan(x).all()


# ---- Params -------------------------------------------------------------------

def test_params_views_and_copies():
    assert P == uhp.Params() and repr(P) == "Params()"
    assert P.l3 == 0.18 and P.k_s == [4000.0] * 4 and P.i_e1 == {"x": 0.0135, "y": 0.00049, "z": 0.0134}
    d = P.to_dict()
    assert list(d)[:3] == ["l1", "l2", "l3"]
    assert uhp.Params.from_dict(d) == P
    q = P.replace(m_e1=0.9, k_s=[3000.0, 3000.0, 3000.0, 3000.0])
    assert q.m_e1 == 0.9 and q.k_s[0] == 3000.0 and P.m_e1 == 0.882
    assert repr(q) == "Params(k_s=[3000.0, 3000.0, 3000.0, 3000.0], m_e1=0.9)"
    assert pickle.loads(pickle.dumps(q)) == q
    assert uhp.Params(m_e1=1.0) != P
    assert "near_singular_margin" in dir(P)
    with pytest.raises(AttributeError):
        P.l11  # noqa: B018
    with pytest.raises(AttributeError):
        P.l3 = 1.0


def test_params_from_daemon_toml(tmp_path):
    f = tmp_path / "uhp.toml"
    f.write_text(
        "# a daemon configuration\n[source]\nkind = \"sim\"\n\n[params]\nm_e2 = 1.3\nk_s = [3900.0, 4000.0, 4000.0, 4100.0]\n"
        "i_e1 = { x = 0.0135, y = 0.0005, z = 0.0134 }\n\n[estimator]\nq_jerk_psd = 1.0\n"
    )
    p = uhp.Params.from_toml(f)
    assert p.m_e2 == 1.3 and p.k_s == [3900.0, 4000.0, 4000.0, 4100.0] and p.i_e1["y"] == 0.0005
    assert p.l1 == P.l1
    f.write_text("[source]\nkind = \"sim\"\n")
    assert uhp.Params.from_toml(str(f)) == P


@pytest.mark.parametrize("text, words", [
    ("[params]\nm_e2 = 1.3\nl33 = 1.0\n", ["line 3", "unknown field `l33`"]),
    ("[params]\nl3 = \"long\"\n", ["line 2", "invalid type"]),
    ("[params]\nl6 = 0.7\n", ["l6 must be smaller than l10"]),
    ("[params]\nk_s = [4000.0, 4000.0]\n", ["line 2"]),
    ("[params\nl3 = 0.2\n", ["line 1"]),
])
def test_params_toml_errors_name_the_place(tmp_path, text, words):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ValueError) as e:
        uhp.Params.from_toml(f)
    msg = str(e.value)
    assert str(f) in msg
    for w in words:
        assert w in msg, msg


def test_params_errors():
    with pytest.raises(OSError):
        uhp.Params.from_toml("/nonexistent/uhp.toml")
    with pytest.raises(ValueError, match="unknown field `l11`"):
        uhp.Params(l11=1.0)
    with pytest.raises(ValueError, match="`m_e1` must be positive"):
        uhp.Params(m_e1=-1.0)
    with pytest.raises(ValueError, match="must be finite"):
        uhp.Params(l1=float("nan"))
    with pytest.raises(ValueError, match="invalid type"):
        uhp.Params.from_dict({"l1": "long"})
    with pytest.raises(ValueError, match="triangle inequality"):
        uhp.Params(i_e1={"x": 1.0, "y": 0.1, "z": 0.1})


# ---- bad inputs ------------------------------------------------------------------

@pytest.mark.parametrize("value, message", [
    ([0.0, 0.0], r"`x_tr`: expected shape \(3,\) or \(N, 3\), got \(2,\)"),
    (np.zeros((4, 2)), r"`x_tr`: expected shape \(3,\) or \(N, 3\), got \(4, 2\)"),
    (np.zeros((2, 2, 3)), r"`x_tr`: expected shape \(3,\) or \(N, 3\), got \(2, 2, 3\)"),
    (0.0, r"`x_tr`: expected shape \(3,\) or \(N, 3\), got \(\)"),
    ([0.0, float("nan"), 0.0], r"`x_tr`: contains NaN"),
    ([[0.0, 0.0, 0.0], [0.0, 0.0, float("inf")]], r"`x_tr`: sample 1 contains an infinite value"),
    (np.array([1 + 2j, 0, 0]), r"`x_tr`: expected real numbers .* got dtype complex128"),
    (["a", "b", "c"], r"`x_tr`: expected real numbers .* got dtype <U1"),
    (np.array([True, False, True]), r"`x_tr`: expected real numbers .* got dtype bool"),
    (np.array([None, 1.0, 2.0], dtype=object), r"`x_tr`: expected real numbers .* got dtype object"),
    ([[0.0, 0.0, 0.0], [0.0, 0.0]], r"`x_tr`"),
])
def test_bad_inputs_raise_value_error(value, message):
    with pytest.raises(ValueError, match=message):
        uhp.cable_lengths(P, value)


def test_bad_batch_lengths_and_params():
    with pytest.raises(ValueError, match="`q` has 4 samples but `qd` has 5"):
        uhp.coriolis(P, np.zeros((4, 2)), np.zeros((5, 2)))
    with pytest.raises(ValueError, match="`j_cn`: expected shape \\(3, 2\\) or \\(N, 3, 2\\), got \\(2, 3\\)"):
        uhp.contact_force_min_norm(np.zeros((2, 3)), np.zeros(2))
    with pytest.raises(TypeError):
        uhp.cable_lengths({"l1": 0.5}, [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="`qdd`: sample 2 contains NaN"):
        q = np.zeros((3, 2))
        qdd = q.copy()
        qdd[2, 1] = np.nan
        uhp.inverse_dynamics(P, q, q, qdd, np.zeros(3))


def test_empty_batch():
    x, ok = uhp.x_cn_from_q(P, np.zeros((0, 2)))
    assert x.shape == (0, 3) and ok.shape == (0,)


def test_stubs_cover_the_extension():
    """uhp/_uhp.pyi (shipped in the wheel) declares every public name and method."""
    import ast
    from pathlib import Path

    stub = Path(uhp.__file__).parent / "_uhp.pyi"
    assert (Path(uhp.__file__).parent / "py.typed").exists()
    tree = ast.parse(stub.read_text())
    declared = set()
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            declared.add(node.name)
        elif isinstance(node, ast.AnnAssign):
            declared.add(node.target.id)
    public = {k for k in dir(uhp._uhp) if not k.startswith("_")}
    assert public <= declared, sorted(public - declared)
    for cls in (n for n in tree.body if isinstance(n, ast.ClassDef)):
        members = {f.name for f in cls.body if isinstance(f, ast.FunctionDef)}
        members |= {a.target.id for a in cls.body if isinstance(a, ast.AnnAssign)}
        real = {k for k in dir(getattr(uhp._uhp, cls.name)) if not k.startswith("_")}
        assert real <= members, (cls.name, sorted(real - members))
    for name in public:
        obj = getattr(uhp._uhp, name)
        if callable(obj):
            assert obj.__doc__ and len(obj.__doc__) > 20, f"{name} has no docstring"


def _batch_in_child(q):
    uhp.set_num_threads(2)
    x, ok = uhp.x_cn_from_q(P, np.tile([0.1, 0.05], (20_000, 1)))
    q.put(bool(ok.all()) and x.shape == (20_000, 3))


def test_batch_threads_work_in_a_forked_child():
    """After a threaded batch in the parent, a forked child (multiprocessing's
    default on Linux before 3.14) runs threaded batches too: the pool's
    threads do not survive fork, so the child builds its own."""
    import multiprocessing as mp
    old = uhp.set_num_threads(2)
    try:
        uhp.x_cn_from_q(P, np.tile([0.1, 0.05], (20_000, 1)))  # the parent's pool
        ctx = mp.get_context("fork")
        q = ctx.Queue()
        child = ctx.Process(target=_batch_in_child, args=(q,))
        child.start()
        child.join(60)
        if child.is_alive():
            child.kill()
            pytest.fail("the batch in the forked child hung")
        assert child.exitcode == 0
        assert q.get(timeout=5)
    finally:
        uhp.set_num_threads(old)


def test_threads_give_the_same_numbers(uhp_rust_reference):
    """A batch split over threads equals the single-threaded batch, bit for bit
    (every batch function shares the loop; two of them checked)."""
    ref = uhp_rust_reference
    args = _inputs(ref, ["q_m", "d_ab", "qd", "qdd"])
    big = [np.tile(a, (40, 1)) for a in args]  # 12,000 samples: several threads
    old = uhp.set_num_threads(1)
    try:
        one, ok1 = uhp.contact_force_estimate(P, *big)
        t1, _ = uhp.dynamics_terms(P, big[0], big[2])
        uhp.set_num_threads(3)
        assert uhp.get_num_threads() == 3
        three, ok3 = uhp.contact_force_estimate(P, *big)
        t3, _ = uhp.dynamics_terms(P, big[0], big[2])
    finally:
        uhp.set_num_threads(old)
    np.testing.assert_array_equal(ok1, ok3)
    assert 0 < ok1.sum() < len(ok1)
    for k in CONTACT_FIELDS:
        np.testing.assert_array_equal(one[k], three[k])
    for k in TERMS_FIELDS:
        np.testing.assert_array_equal(t1[k], t3[k])
    with pytest.raises(ValueError, match="at least 1"):
        uhp.set_num_threads(0)
