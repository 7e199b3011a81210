//! `uhp.Estimator`, `uhp.MomentumObserver` and `uhp.Simulator`.
use crate::array::{arg, common_n, outs_to_py, Arg};
use crate::convert::{from_py, merge_kwargs, to_py};
use crate::params::PyParams;
use crate::records::{
    estimate_layout, estimate_rows, estimates_to_py, samples_from_py, samples_to_py, truths_to_py,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use uhp_dyn::{Estimator, EstimatorConfig, MomentumObserver};
use uhp_kin::{Model, Params};
use uhp_sim::{SimConfig, Simulator};

fn params_or_default(p: Option<PyRef<'_, PyParams>>) -> Params {
    p.map(|p| p.inner).unwrap_or(Params::TABLE1)
}

/// The model of `p`; a bad parameter set is a ValueError that starts with `what`.
fn model_of(p: Params, what: &str) -> PyResult<Model> {
    Model::new(p).map_err(|e| PyValueError::new_err(format!("{what}: {e}")))
}

/// The streaming estimator (uhp_dyn::Estimator): one sample in, one
/// estimate out, fixed size.
///
/// `Estimator(params=None, config=None, **settings)`: `params` defaults to
/// Table 1; `config` is a dict of EstimatorConfig settings (the daemon's
/// `[estimator]` table), missing keys take their defaults, `settings`
/// override single keys (`Estimator(pose_source="sea")`).
///
/// A sample is a dict, a record of `uhp.SAMPLE_DTYPE` or (for `run`) a
/// structured array or dict of N-sample arrays with the fields t, q_m, d_ab
/// and optionally inclinometer, tau_m, f_cn (None, missing or NaN = the
/// channel is absent; the estimate's flags say so). Estimates are records
/// of `uhp.ESTIMATE_DTYPE`, byte for byte the Rust `#[repr(C)] Estimate`.
#[pyclass(name = "Estimator", module = "uhp")]
pub struct PyEstimator {
    inner: Estimator,
}

#[pymethods]
impl PyEstimator {
    #[new]
    #[pyo3(signature = (params=None, config=None, **settings))]
    fn new<'py>(
        py: Python<'py>,
        params: Option<PyRef<'py, PyParams>>,
        config: Option<&Bound<'py, PyAny>>,
        settings: Option<&Bound<'py, PyDict>>,
    ) -> PyResult<Self> {
        let merged = merge_kwargs(py, config, settings)?;
        let cfg: EstimatorConfig = from_py(merged.as_ref(), "estimator config")?;
        let inner = Estimator::new(model_of(params_or_default(params), "estimator")?, cfg)
            .map_err(|e| PyValueError::new_err(format!("estimator: {e}")))?;
        Ok(Self { inner })
    }

    /// Estimate from one sample; returns one record of ESTIMATE_DTYPE.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        sample: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let (n, s) = samples_from_py(py, sample)?;
        if n.is_some() {
            return Err(PyValueError::new_err(
                "step() takes one sample; use run() for a batch",
            ));
        }
        let e = self.inner.step(&s[0]);
        estimates_to_py(py, &[e])?.get_item(0)
    }

    /// Estimate from N samples in order (the state carries on from the
    /// previous call); returns a structured array of ESTIMATE_DTYPE, shape (N,).
    /// The loop runs in Rust with the GIL released.
    fn run<'py>(
        &mut self,
        py: Python<'py>,
        samples: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let (_, s) = samples_from_py(py, samples)?;
        let est = &mut self.inner;
        let rows = py.detach(move || estimate_rows(s.len(), s.iter().map(|x| est.step(x))));
        rows.into_py(py, estimate_layout().dtype(py)?)
    }

    /// Restart the filters and the observer; the next sample initialises them.
    fn reset(&mut self) {
        self.inner.reset();
    }

    /// The model parameters in use.
    #[getter]
    fn params(&self) -> PyParams {
        PyParams {
            inner: *self.inner.params(),
        }
    }

    /// Every estimator setting as a dict (a copy).
    #[getter]
    fn config<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_py(py, self.inner.config())
    }
}

/// The generalized-momentum observer (De Luca; docs/model.md Sec. 7):
/// p = M q', r = K_O [p - p(0) - integral(J_Tr^T F_Tr - beta + r)],
/// with beta = g - dT/dq. r tracks tau_c = J_Cn^T F_Cn through a first-order
/// filter of bandwidth K_O, with no q'' and no differentiated noise.
///
/// `MomentumObserver(gain=150.0)`: K_O per coordinate (1/s), a number or a
/// pair. The inputs of `step` come from `uhp.dynamics_terms`:
/// p = terms["momentum"], beta = terms["observer_beta"], tau_tr = J_Tr^T F_Tr.
#[pyclass(name = "MomentumObserver", module = "uhp")]
pub struct PyObserver {
    inner: MomentumObserver,
}

fn gain_pair(g: &Bound<'_, PyAny>) -> PyResult<[f64; 2]> {
    let v: [f64; 2] = if let Ok(x) = g.extract::<f64>() {
        [x, x]
    } else {
        g.extract::<[f64; 2]>()
            .map_err(|_| PyValueError::new_err("gain: expected a number or a pair of numbers"))?
    };
    if !v.iter().all(|x| x.is_finite() && *x > 0.0) {
        return Err(PyValueError::new_err(format!(
            "gain must be finite and positive, got {v:?}"
        )));
    }
    Ok(v)
}

#[pymethods]
impl PyObserver {
    #[new]
    #[pyo3(signature = (gain=None))]
    fn new(gain: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        let g = match gain {
            Some(g) => gain_pair(g)?,
            None => EstimatorConfig::default().observer_gain,
        };
        Ok(Self {
            inner: MomentumObserver::new(g),
        })
    }

    /// K_O per coordinate (1/s).
    #[getter]
    fn gain(&self) -> (f64, f64) {
        (self.inner.gain[0], self.inner.gain[1])
    }

    /// Forget the history; the next step restarts from r = 0.
    fn reset(&mut self) {
        self.inner.reset();
    }

    /// The current estimate of tau_c, shape (2,).
    fn residual<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let r = self.inner.residual();
        Ok(numpy::PyArray1::from_vec(py, vec![r[0], r[1]]).into_any())
    }

    /// One step of length dt with the momentum p = M q', the known
    /// generalized force tau_tr = J_Tr^T F_Tr and beta = g - dT/dq; returns r.
    ///
    /// dt float|(N,), p, tau_tr, beta (2,)|(N, 2) -> r (2,)|(N, 2). With N
    /// samples the steps run in order (GIL released) and every r is returned.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        dt: &Bound<'py, PyAny>,
        p: &Bound<'py, PyAny>,
        tau_tr: &Bound<'py, PyAny>,
        beta: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let d = arg(py, dt, "dt", &[])?;
        let pa = arg(py, p, "p", &[2])?;
        let ta = arg(py, tau_tr, "tau_tr", &[2])?;
        let ba = arg(py, beta, "beta", &[2])?;
        let n = common_n(&[("dt", &d), ("p", &pa), ("tau_tr", &ta), ("beta", &ba)])?;
        let count = n.unwrap_or(1);
        if let Some(k) = (0..count)
            .position(|i| d.row(i)[0].partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater))
        {
            return Err(PyValueError::new_err(format!(
                "`dt` must be positive (sample {k})"
            )));
        }
        let obs = &mut self.inner;
        let all: [&Arg; 4] = [&d, &pa, &ta, &ba];
        let data: Vec<f64> = py.detach(move || {
            let mut out = Vec::with_capacity(2 * count);
            for i in 0..count {
                let r = obs.step(
                    all[0].row(i)[0],
                    &all[1].v2(i),
                    &all[2].v2(i),
                    &all[3].v2(i),
                );
                out.extend_from_slice(r.as_slice());
            }
            out
        });
        outs_to_py(py, n, crate::array::single_output(&[2], count, data), None)
    }
}

/// A deterministic simulator of the whole robot (uhp_sim::Simulator): two
/// motors with Eq. 11 under a position controller, the four cables with
/// pretension and slack, the pantograph, a patient's spring-damper pull at
/// the handle and the sensors of docs/model.md Sec. 9 (quantisation, seeded noise).
///
/// `Simulator(params=None, config=None, **settings)`: `params` are the
/// robot's true parameters (Table 1 by default); `config` is a dict of
/// SimConfig settings (the daemon's `[sim]` table: seed, sample_period,
/// substeps, motors, controller, human, sensors, lock_pantograph,
/// initial_q, ...), `settings` override single top-level keys
/// (`Simulator(seed=3, human={"enabled": True})`).
#[pyclass(name = "Simulator", module = "uhp")]
pub struct PySimulator {
    pub inner: Simulator,
}

impl PySimulator {
    pub fn build<'py>(
        py: Python<'py>,
        params: Option<PyRef<'py, PyParams>>,
        config: Option<&Bound<'py, PyAny>>,
        settings: Option<&Bound<'py, PyDict>>,
    ) -> PyResult<Simulator> {
        let merged = merge_kwargs(py, config, settings)?;
        let cfg: SimConfig = from_py(merged.as_ref(), "sim config")?;
        Simulator::new(model_of(params_or_default(params), "simulator")?, cfg)
            .map_err(|e| PyValueError::new_err(format!("simulator: {e}")))
    }
}

#[pymethods]
impl PySimulator {
    #[new]
    #[pyo3(signature = (params=None, config=None, **settings))]
    fn new<'py>(
        py: Python<'py>,
        params: Option<PyRef<'py, PyParams>>,
        config: Option<&Bound<'py, PyAny>>,
        settings: Option<&Bound<'py, PyDict>>,
    ) -> PyResult<Self> {
        Ok(Self {
            inner: Self::build(py, params, config, settings)?,
        })
    }

    /// Advance one sample period: (sample record of SAMPLE_DTYPE, truth
    /// record of TRUTH_DTYPE).
    fn step<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        let s = self.inner.step();
        PyTuple::new(
            py,
            [
                samples_to_py(py, &[s.sample])?.get_item(0)?,
                truths_to_py(py, &[s.truth])?.get_item(0)?,
            ],
        )
    }

    /// Advance n sample periods (GIL released): (samples, truth), structured
    /// arrays of SAMPLE_DTYPE and TRUTH_DTYPE, shape (n,).
    fn run<'py>(&mut self, py: Python<'py>, n: usize) -> PyResult<Bound<'py, PyTuple>> {
        let sim = &mut self.inner;
        let steps: Vec<uhp_sim::SimStep> = py.detach(move || (0..n).map(|_| sim.step()).collect());
        let samples: Vec<_> = steps.iter().map(|s| s.sample).collect();
        let truth: Vec<_> = steps.iter().map(|s| s.truth).collect();
        PyTuple::new(
            py,
            [samples_to_py(py, &samples)?, truths_to_py(py, &truth)?],
        )
    }

    /// Simulated time (s) of the last sample.
    #[getter]
    fn time(&self) -> f64 {
        self.inner.time()
    }

    /// The robot's true parameters.
    #[getter]
    fn params(&self) -> PyParams {
        PyParams {
            inner: *self.inner.params(),
        }
    }

    /// Every simulator setting as a dict (a copy).
    #[getter]
    fn config<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_py(py, self.inner.config())
    }
}
