"""uhp.Simulator, uhp.Estimator and uhp.MomentumObserver against the Rust
crates (bit for bit), the record dtypes, configuration and bad inputs."""
from __future__ import annotations

import numpy as np
import pytest

import uhp

P = uhp.Params()


def _col(rows, name):
    return np.array([[np.nan if v is None else v for v in np.atleast_1d(r[name])] for r in rows], dtype=np.float64)


@pytest.fixture(scope="module")
def sim_ref(uhp_rust_reference):
    return uhp_rust_reference["sim"]


@pytest.fixture(scope="module")
def sim_run(sim_ref):
    sim = uhp.Simulator(seed=sim_ref["seed"], human={"enabled": True})
    return sim.run(sim_ref["steps"])


def test_simulator_equals_rust(sim_ref, sim_run):
    samples, truth = sim_run
    assert samples.dtype == uhp.SAMPLE_DTYPE and truth.dtype == uhp.TRUTH_DTYPE
    for name in uhp.SAMPLE_DTYPE.names:
        np.testing.assert_array_equal(samples[name].reshape(len(samples), -1), _col(sim_ref["samples"], name), err_msg=name)
    for name in sim_ref["truth"][0]:
        got = truth[name].reshape(len(truth), -1).astype(np.float64)
        np.testing.assert_array_equal(got, _col(sim_ref["truth"], name).astype(np.float64), err_msg=name)


def test_simulator_step_equals_run(sim_ref, sim_run):
    sim = uhp.Simulator(seed=sim_ref["seed"], human={"enabled": True})
    samples, truth = sim_run
    for i in range(50):
        s, t = sim.step()
        assert s.tobytes() == samples[i].tobytes()
        assert t.tobytes() == truth[i].tobytes()
    assert sim.time == pytest.approx(0.05)


def test_estimator_equals_rust(sim_ref, sim_run):
    samples, _ = sim_run
    est = uhp.Estimator().run(samples)
    assert est.dtype == uhp.ESTIMATE_DTYPE and len(est) == sim_ref["steps"]
    ref = sim_ref["estimates"]
    assert list(ref[0].keys()) == list(uhp.ESTIMATE_DTYPE.names), "ESTIMATE_DTYPE mirrors the Rust struct field for field"
    for name in uhp.ESTIMATE_DTYPE.names:
        got = est[name].reshape(len(est), -1).astype(np.float64)
        np.testing.assert_array_equal(got, _col(ref, name), err_msg=name)
    # Sanity of what was compared: the run has contact forces and valid estimates.
    assert np.nanmax(np.abs(est["f_cn"][500:])) > 5.0
    assert (est["flags"][200:] & uhp.FLAGS["UNTRUSTED"] == 0).mean() > 0.9


def test_estimator_step_equals_run_and_reset(sim_run):
    samples, _ = sim_run
    batch = uhp.Estimator().run(samples[:300])
    e = uhp.Estimator()
    steps = np.array([e.step(samples[i]) for i in range(300)], dtype=uhp.ESTIMATE_DTYPE)
    assert steps.tobytes() == batch.tobytes()
    e.reset()
    assert e.run(samples[:300]).tobytes() == batch.tobytes()
    # run() carries the state on: two halves equal one whole.
    e2 = uhp.Estimator()
    halves = np.concatenate([e2.run(samples[:150]), e2.run(samples[150:300])])
    assert halves.tobytes() == batch.tobytes()


def test_estimator_inputs_dict_and_missing_channels(sim_run):
    samples, _ = sim_run
    s = samples[:200]
    d = {name: s[name] for name in uhp.SAMPLE_DTYPE.names}
    assert uhp.Estimator().run(d).tobytes() == uhp.Estimator().run(s).tobytes()
    # Absent optional channels: missing keys, None and NaN are the same thing.
    without = {"t": s["t"], "q_m": s["q_m"], "d_ab": s["d_ab"]}
    a = uhp.Estimator().run(without)
    b = uhp.Estimator().run(dict(without, inclinometer=None, tau_m=None, f_cn=None))
    nan = s.copy()
    for name in ("inclinometer", "tau_m", "f_cn"):
        nan[name] = np.nan
    c = uhp.Estimator().run(nan)
    assert a.tobytes() == b.tobytes() == c.tobytes()
    assert np.all(a["flags"] & uhp.FLAGS["MISSING_INPUT"])  # the fused pose lacks the inclinometer
    assert np.isnan(a["d_ab_from_torque"]).all()
    # One sample as a plain dict of lists.
    e = uhp.Estimator(pose_source="sea")
    r = e.step({"t": 0.0, "q_m": [0.0, 0.0], "d_ab": [0.0, 0.0]})
    assert r.dtype == uhp.ESTIMATE_DTYPE and r["t"] == 0.0
    np.testing.assert_allclose(r["x_cn"], [0.0, 0.0, 0.574], atol=1e-12)
    assert uhp.flag_names(r["flags"]) == ["WARMING_UP"]


def test_estimate_dtype_is_the_repr_c_struct(uhp_rust_reference):
    dt = uhp.ESTIMATE_DTYPE
    assert dt.itemsize == uhp_rust_reference["size_of_estimate"] == 440
    end = 0
    for name in dt.names:
        sub, off = dt.fields[name][:2]
        assert off == end, f"{name} at {off}, expected {end} (repr(C), no padding)"
        end = off + sub.itemsize
    assert end == dt.itemsize
    assert dt["flags"] == np.dtype("u4") and dt["reserved"] == np.dtype("u4")


def test_estimator_config():
    e = uhp.Estimator()
    cfg = e.config
    assert cfg["pose_source"] == "fused" and cfg["motion_filter"] == "force_bank"
    e2 = uhp.Estimator(config=cfg, observer_gain=[100.0, 90.0])
    assert e2.config["observer_gain"] == [100.0, 90.0] and e2.config["pose_source"] == "fused"
    assert uhp.Estimator(P.replace(m_e1=1.0)).params.m_e1 == 1.0
    with pytest.raises(ValueError, match="unknown field `pose`"):
        uhp.Estimator(pose="sea")
    with pytest.raises(ValueError, match="unknown variant `best`"):
        uhp.Estimator(pose_source="best")
    with pytest.raises(ValueError, match="observer_gain\\[0\\]"):
        uhp.Estimator(observer_gain=[-1.0, 1.0])
    with pytest.raises(ValueError, match="must be finite"):
        uhp.Estimator(q_jerk_psd=float("nan"))


def test_estimator_bad_samples():
    e = uhp.Estimator()
    with pytest.raises(ValueError, match="missing field `d_ab`"):
        e.step({"t": 0.0, "q_m": [0.0, 0.0]})
    with pytest.raises(ValueError, match="unknown field `qm`"):
        e.step({"t": 0.0, "qm": [0.0, 0.0], "d_ab": [0.0, 0.0]})
    with pytest.raises(ValueError, match=r"`q_m`: expected shape \(2,\) or \(N, 2\)"):
        e.run({"t": np.zeros(3), "q_m": np.zeros((3, 3)), "d_ab": np.zeros((3, 2))})
    with pytest.raises(ValueError, match="`t` has 3 samples but `d_ab` has 4"):
        e.run({"t": np.zeros(3), "q_m": np.zeros((3, 2)), "d_ab": np.zeros((4, 2))})
    with pytest.raises(ValueError, match="infinite"):
        e.run({"t": np.zeros(2), "q_m": np.array([[0.0, np.inf], [0.0, 0.0]]), "d_ab": np.zeros((2, 2))})
    with pytest.raises(ValueError, match="step\\(\\) takes one sample"):
        e.step({"t": np.zeros(2), "q_m": np.zeros((2, 2)), "d_ab": np.zeros((2, 2))})
    with pytest.raises(ValueError, match="structured array"):
        e.run(np.zeros((3, 5)))
    # NaN sensor values are absent channels, flagged, not errors.
    r = e.step({"t": 0.0, "q_m": [np.nan, 0.0], "d_ab": [0.0, 0.0]})
    assert r["flags"] & uhp.FLAGS["MISSING_INPUT"]


def test_observer_equals_rust(sim_ref):
    truth = sim_ref["truth"]
    q, qd = _col(truth, "q"), _col(truth, "qd")
    terms, ok = uhp.dynamics_terms(P, q, qd)
    assert ok.all()
    tau_tr = np.array(sim_ref["observer_tau_tr"])
    # J_Tr^T F_Tr from the Python side agrees with the Rust product to rounding.
    np.testing.assert_allclose(np.einsum("nij,ni->nj", terms["j_tr"], _col(truth, "f_tr")), tau_tr, rtol=1e-12, atol=1e-12)
    obs = uhp.MomentumObserver(sim_ref["observer_gain"])
    r = obs.step(sim_ref["observer_dt"], terms["momentum"], tau_tr, terms["observer_beta"])
    want = np.array(sim_ref["observer_residual"])
    np.testing.assert_array_equal(r, want)
    np.testing.assert_array_equal(obs.residual(), want[-1])
    obs.reset()
    single = np.array([obs.step(1e-3, terms["momentum"][i], tau_tr[i], terms["observer_beta"][i]) for i in range(100)])
    np.testing.assert_array_equal(single, want[:100])
    # After the filter settles the residual tracks the true tau_c.
    err = np.abs(want[300:] - _col(truth, "tau_c")[300:])
    assert err.max() < 0.05 * np.abs(_col(truth, "tau_c")[300:]).max() + 0.1


def test_observer_bad_inputs():
    assert uhp.MomentumObserver().gain == (150.0, 150.0)
    assert uhp.MomentumObserver(80.0).gain == (80.0, 80.0)
    with pytest.raises(ValueError, match="gain"):
        uhp.MomentumObserver(-1.0)
    with pytest.raises(ValueError, match="gain"):
        uhp.MomentumObserver([1.0, 2.0, 3.0])
    obs = uhp.MomentumObserver()
    with pytest.raises(ValueError, match="`dt` must be positive"):
        obs.step(0.0, [0.0, 0.0], [0.0, 0.0], [0.0, 0.0])
    with pytest.raises(ValueError, match="`p`: contains NaN"):
        obs.step(1e-3, [np.nan, 0.0], [0.0, 0.0], [0.0, 0.0])


def test_simulator_config_and_errors():
    sim = uhp.Simulator(seed=3)
    cfg = sim.config
    assert cfg["seed"] == 3 and cfg["human"]["enabled"] is False and cfg["sample_period"] == 1e-3
    a, _ = uhp.Simulator(config=cfg).run(20)
    b, _ = uhp.Simulator(seed=3).run(20)
    c, _ = uhp.Simulator(seed=4).run(20)
    assert a.tobytes() == b.tobytes() != c.tobytes()
    locked, truth = uhp.Simulator(lock_pantograph=True).run(50)
    assert np.all(truth["q"] == 0.0)
    with pytest.raises(ValueError, match="unknown field `sead`"):
        uhp.Simulator(sead=3)
    with pytest.raises(ValueError, match="substeps"):
        uhp.Simulator(substeps=0)
    with pytest.raises(ValueError, match="initial pose"):
        uhp.Simulator(initial_q=[0.5, 0.0])
    with pytest.raises(ValueError, match="invalid parameters"):
        uhp.Simulator(P.replace(l6=0.7))


def test_simulator_patient_force_models():
    """The simulator's patient-force models by keyword: the truth's F_Cn is the model's."""
    steps = {"kind": "steps", "amplitude": [10.0, -4.0, 0.0], "step_on": 0.2, "step_off": 0.2,
             "step_rise": 0.01, "step_delay": 0.1}
    _, truth = uhp.Simulator(patient_force=steps).run(400)
    assert np.all(truth["f_cn"][50] == 0.0)
    assert list(truth["f_cn"][199]) == [10.0, -4.0, 0.0]
    rand = {"kind": "random", "amplitude": [5.0, 5.0, 0.0], "band": [0.5, 3.0], "seed": 9}
    _, a = uhp.Simulator(patient_force=rand).run(3000)
    _, b = uhp.Simulator(patient_force={**rand, "seed": 10}).run(3000)
    assert 3.0 < np.sqrt(np.mean(a["f_cn"][1000:, 0] ** 2)) < 7.0
    assert not np.array_equal(a["f_cn"], b["f_cn"])
    with pytest.raises(ValueError, match="patient_force.band"):
        uhp.Simulator(patient_force={"kind": "random", "band": [3.0, 1.0]})
    with pytest.raises(ValueError, match="unknown variant `sawtooth`"):
        uhp.Simulator(patient_force={"kind": "sawtooth"})


def test_dataframe_and_flags(sim_run):
    samples, truth = sim_run
    est = uhp.Estimator().run(samples[:100])
    df = uhp.to_dataframe(est)
    assert df.index.name == "t" and len(df) == 100
    assert "x_cn[2]" in df.columns and "flags" in df.columns and df["flags"].dtype == np.uint32
    assert uhp.to_dataframe(truth[:10], index=None)["slack[3]"].dtype == np.bool_
    with pytest.raises(ValueError):
        uhp.to_dataframe(np.zeros(3))
    assert uhp.flag_names(uhp.FLAGS["SLACK"] | uhp.FLAGS["SLACK_C"] | uhp.FLAGS["WARMING_UP"]) == ["SLACK", "WARMING_UP", "SLACK_C"]
    assert uhp.flag_names(0) == []
