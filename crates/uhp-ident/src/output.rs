//! What identification writes: the parameter file the daemon loads
//! (`params_file = "..."` in its configuration) with the fitted values,
//! their 1-sigma, identifiability and the residuals in an
//! `[identification]` table beside `[params]`, and a PNG of measured vs
//! predicted.

use super::fit::{motor_prediction, pantograph_sides};
use super::{IdentError, Identification};
use plotters::prelude::*;
use std::path::Path;
use uhp_daemon::params_file::{
    FigureRecord, HeldOutRecord, IdentificationRecord, ParameterRecord, ParamsFile, ResidualRecord,
};
use uhp_kin::Params;

/// One plot panel: its title, three (t, value) series and their labels.
type Panel = (String, [Vec<(f64, f64)>; 3], [&'static str; 3]);

impl Identification {
    pub fn record(&self, log: &str) -> IdentificationRecord {
        IdentificationRecord {
            log: log.to_string(),
            samples: self.stats.samples,
            seconds: self.stats.seconds,
            contact_force_measured: self.stats.contact_force_measured,
            max_tilt_deg: self.stats.max_tilt_deg,
            parameter: self
                .fitted
                .iter()
                .map(|f| ParameterRecord {
                    name: f.name.to_string(),
                    prior: f.prior,
                    value: f.value,
                    sigma: f.sigma,
                    identified: f.identified,
                    note: f.note.clone(),
                })
                .collect(),
            residual: self
                .residuals
                .iter()
                .map(|(g, n, a, b)| ResidualRecord {
                    group: g.clone(),
                    rows: *n,
                    rms_prior: *a,
                    rms_fit: *b,
                })
                .collect(),
            held_out: Some(self.held_out_record()),
        }
    }

    fn held_out_record(&self) -> HeldOutRecord {
        let h = &self.held_out;
        HeldOutRecord {
            from_t: h.from_t,
            seconds: h.seconds,
            chosen: h.chosen.clone(),
            tolerance: h.tolerance,
            verdict: self.verdict(),
            figure: h
                .figures
                .iter()
                .map(|f| FigureRecord {
                    name: f.name.clone(),
                    unit: f.unit.to_string(),
                    prior: f.prior,
                    fit: f.fit,
                    worse: f.worse(h.tolerance),
                })
                .collect(),
        }
    }

    /// The held-out check in words.
    pub fn verdict(&self) -> String {
        if self.held_out.worse().is_empty() {
            "no worse than the prior".into()
        } else {
            format!("WORSE than the prior: {}", self.held_out.worse_summary())
        }
    }

    /// The parameter file's text.
    pub fn to_toml(&self, log: &str) -> Result<String, IdentError> {
        let file = ParamsFile {
            params: self.params,
            identification: Some(self.record(log)),
        };
        let body = toml::to_string(&file).map_err(|e| IdentError::Write {
            path: "parameter file".into(),
            reason: e.to_string(),
        })?;
        let mut head = String::from(
            "# Robot parameters fitted by `uhp-ident` (docs/identification.md).\n\
             # Use them with `params_file = \"<this file>\"` in the daemon configuration.\n\
             # [params] is what the estimator uses; [identification] records how each value\n\
             # was obtained (1-sigma, identifiable or kept at the prior) and the residuals.\n",
        );
        head += &format!(
            "# Held-out check ({:.1} s from t = {:.1} s, not used by the fit): {}.\n",
            self.held_out.seconds,
            self.held_out.from_t,
            self.verdict()
        );
        if !self.held_out.worse().is_empty() {
            head += "# WARNING: written on request although worse than the prior on data the fit\n\
                     # did not use; the prior may serve this robot better.\n";
        }
        for f in &self.fitted {
            head += &format!(
                "#   {:<8} {:>13.6e} +- {:<10.3e} (prior {:.6e}) {}\n",
                f.name,
                f.value,
                f.sigma,
                f.prior,
                if f.identified {
                    "identified"
                } else if f.value == f.prior {
                    "not identified, kept at the prior"
                } else {
                    "not identified on its own (joint fit)"
                }
            );
        }
        Ok(head + "\n" + &body)
    }

    /// Write the parameter file; refused when the held-out check finds the
    /// fit worse than the prior, unless `write_if_worse`.
    pub fn write_toml(&self, path: &Path, log: &str) -> Result<(), IdentError> {
        if !self.held_out.worse().is_empty() && !self.write_if_worse {
            return Err(IdentError::WorseThanPrior(self.held_out.worse_summary()));
        }
        let text = self.to_toml(log)?;
        std::fs::write(path, text).map_err(|e| IdentError::Write {
            path: path.display().to_string(),
            reason: e.to_string(),
        })
    }

    /// Measured vs predicted, with the prior and with the fit: both motor
    /// torques and both pantograph generalized forces, over `seconds`.
    pub fn plot(&self, path: &Path, seconds: f64) -> Result<(), IdentError> {
        let err = |reason: String| IdentError::Write {
            path: path.display().to_string(),
            reason,
        };
        uhp_plot::ensure_font().map_err(err)?;
        let t0 = self
            .rows
            .motor
            .first()
            .map(|r| r.t)
            .unwrap_or(0.0)
            .min(self.rows.pantograph.first().map(|r| r.t).unwrap_or(0.0));
        let in_window = |t: f64| t - t0 <= seconds;
        let beta0 = self.prior.beta;
        let mut panels: Vec<Panel> = Vec::new();
        for (j, beta0_j) in beta0.into_iter().enumerate() {
            let rows: Vec<_> = self
                .rows
                .motor
                .iter()
                .filter(|r| r.j == j && in_window(r.t))
                .collect();
            let pts = |f: &dyn Fn(&super::rows::MotorRow) -> f64| {
                rows.iter().map(|r| (r.t - t0, f(r))).collect()
            };
            panels.push((
                format!("motor {} torque tau_m{} (N m)", j + 1, j + 1),
                [
                    pts(&|r| r.tau),
                    pts(&|r| motor_prediction(&self.prior, r, beta0_j)),
                    pts(&|r| motor_prediction(&self.params, r, beta0_j)),
                ],
                ["measured", "Eq. 11 with the prior", "Eq. 11 with the fit"],
            ));
        }
        for i in 0..2 {
            let rows: Vec<_> = self
                .rows
                .pantograph
                .iter()
                .filter(|r| in_window(r.t))
                .collect();
            let pts = |p: &Params, inertial: bool| -> Vec<(f64, f64)> {
                rows.iter()
                    .map(|r| {
                        let (c, m) = pantograph_sides(p, r, i);
                        (r.t - t0, if inertial { m } else { c })
                    })
                    .collect()
            };
            panels.push((
                format!(
                    "pantograph, {}: J_Tr^T F_Tr + J_Cn^T F_Cn (springs) vs M q'' + c + g (N m)",
                    ["alpha", "beta"][i]
                ),
                [
                    pts(&self.params, false),
                    pts(&self.prior, true),
                    pts(&self.params, true),
                ],
                [
                    "springs (fitted k, n0)",
                    "M q'' + c + g with the prior",
                    "M q'' + c + g with the fit",
                ],
            ));
        }
        let (width, panel_h) = (1400u32, 280u32);
        let e = |x: &dyn std::fmt::Display| err(x.to_string());
        let root = BitMapBackend::new(path, (width, 50 + panel_h * panels.len() as u32))
            .into_drawing_area();
        root.fill(&WHITE).map_err(|x| e(&x))?;
        let root = root
            .titled(
                "uhp-ident: measured vs predicted",
                ("sans-serif", 22).into_font(),
            )
            .map_err(|x| e(&x))?;
        let colors = [
            RGBColor(0, 0, 0),
            RGBColor(213, 94, 0),
            RGBColor(0, 114, 178),
        ];
        for (area, (title, series, labels)) in
            root.split_evenly((panels.len(), 1)).iter().zip(&panels)
        {
            let all = series.iter().flatten();
            let (mut y0, mut y1) = all
                .clone()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                    (a.min(p.1), b.max(p.1))
                });
            if !(y0.is_finite() && y1 > y0) {
                (y0, y1) = (-1.0, 1.0);
            }
            let pad = 0.05 * (y1 - y0);
            let x1 = all.map(|p| p.0).fold(1e-3, f64::max);
            let mut chart = ChartBuilder::on(area)
                .caption(title, ("sans-serif", 16))
                .margin(8)
                .margin_right(20)
                .x_label_area_size(34)
                .y_label_area_size(70)
                .build_cartesian_2d(0.0..x1, (y0 - pad)..(y1 + pad))
                .map_err(|x| e(&x))?;
            chart
                .configure_mesh()
                .x_desc("t (s)")
                .label_style(("sans-serif", 13))
                .light_line_style(RGBColor(235, 235, 235))
                .draw()
                .map_err(|x| e(&x))?;
            for (k, s) in series.iter().enumerate() {
                let c = colors[k];
                chart
                    .draw_series(
                        s.iter()
                            .map(|p| Circle::new(*p, if k == 0 { 2 } else { 1 }, c.filled())),
                    )
                    .map_err(|x| e(&x))?
                    .label(labels[k])
                    .legend(move |(x, y)| Circle::new((x + 8, y), 3, c.filled()));
            }
            uhp_plot::draw_legend(&mut chart).map_err(|x| e(&x))?;
        }
        root.present().map_err(|x| e(&x))?;
        Ok(())
    }
}
