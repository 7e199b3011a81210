//! The fleet's plan: who trains on which robot when, how the simulated
//! patient is set for that week, which faults a session gets. Pure and
//! deterministic in the spec (the same spec plans the same fleet).

use uhp_kin::Params;
use uhp_sim::sim::SimConfig;

pub struct FleetSpec {
    pub robots: usize,
    pub patients: usize,
    pub weeks: usize,
    pub sessions_per_week: usize,
    pub seconds: f64,
    /// Days since 1970-01-01 of the first week's Monday.
    pub start_day: i64,
    pub seed: u64,
    pub cut_one: bool,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FaultPlan {
    /// Motor 1's spring potentiometer frozen during these input cycles.
    StuckPotentiometer { from: u64, to: u64 },
    /// Every frame lost with probability `p` (a worn connector).
    LostFrames { p: f64, seed: u64 },
    /// The bus off during these input cycles.
    BusOff { from: u64, to: u64 },
}

#[derive(Clone, Debug)]
pub struct SessionPlan {
    pub index: usize,
    pub robot_id: String,
    pub patient_id: String,
    pub week: usize,
    pub start_ns: u64,
    pub seconds: f64,
    /// The simulated robot of this session (seed, patient).
    pub sim: SimConfig,
    /// The robot's true parameters (the estimator keeps the nominal ones).
    pub true_params: Params,
    pub faults: Vec<FaultPlan>,
    /// The log is cut after the run, as a crash would leave it.
    pub cut: bool,
}

pub fn robot_id(r: usize) -> String {
    format!("r{:02}", r + 1)
}

pub fn patient_id(k: usize) -> String {
    format!("p{:03}", k + 1)
}

/// Week `w` of `weeks` as progress 0..=1.
fn progress(w: usize, weeks: usize) -> f64 {
    if weeks > 1 {
        w as f64 / (weeks - 1) as f64
    } else {
        0.0
    }
}

/// Patient `k` in week `w`: reach, pull and pace grow with the weeks.
fn patient(base: &SimConfig, k: usize, w: usize, weeks: usize) -> uhp_sim::sim::HumanConfig {
    let p = progress(w, weeks);
    let kind = (k % 3) as f64;
    let mut h = base.human;
    h.enabled = true;
    let reach = (0.8 + 0.1 * kind) * (0.5 + 0.5 * p);
    h.amplitude = [0.05 * reach, 0.05 * reach, 0.008 * reach];
    h.stiffness = (400.0 + 100.0 * kind) * (0.6 + 0.4 * p);
    h.damping = 15.0;
    h.period = (8.0 - kind) * (1.25 - 0.25 * p);
    h.variation = 0.3 + 0.1 * kind;
    h
}

/// The exercise the robot guides patient `k` through in week `w`: the
/// therapist widens the drums' strokes (x0.5 -> x1) and quickens them as the
/// patient improves.
fn exercise(base: &SimConfig, k: usize, w: usize, weeks: usize) -> uhp_sim::sim::MotorProfile {
    let p = progress(w, weeks);
    let mut m = base.motors;
    let scale = (0.9 + 0.05 * (k % 3) as f64) * (0.5 + 0.5 * p);
    for j in 0..2 {
        m.amplitude[j] = base.motors.amplitude[j] * scale;
        m.period[j] = base.motors.period[j] * (1.25 - 0.25 * p);
    }
    m
}

/// Robot `r`'s true spring stiffnesses: -3 %, 0, +3 % of the nominal.
fn true_params(nominal: &Params, r: usize) -> Params {
    let mut p = *nominal;
    let scale = 1.0 + 0.03 * ((r % 3) as f64 - 1.0);
    for k in p.k_s.iter_mut() {
        *k *= scale;
    }
    p
}

pub fn plan(spec: &FleetSpec, base: &SimConfig) -> Result<Vec<SessionPlan>, String> {
    if spec.robots == 0 || spec.patients == 0 || spec.weeks == 0 || spec.sessions_per_week == 0 {
        return Err("robots, patients, weeks and sessions per week must be positive".into());
    }
    if !(spec.seconds.is_finite() && spec.seconds >= 1.0) {
        return Err(format!("session length {} s: at least 1 s", spec.seconds));
    }
    let nominal = Params::default();
    let cycles = (spec.seconds * 1000.0) as u64;
    let aging = (spec.robots >= 2).then_some(spec.robots - 1);
    let mut out = Vec::new();
    for w in 0..spec.weeks {
        for j in 0..spec.sessions_per_week {
            for k in 0..spec.patients {
                let r = k % spec.robots;
                let day = spec.start_day + 7 * w as i64 + (j * 7 / spec.sessions_per_week) as i64;
                let start_s = day * 86_400 + (8 + k as i64 % 10) * 3600;
                let mut sim = *base;
                sim.seed = spec.seed * 1_000_003 + out.len() as u64;
                sim.human = patient(base, k, w, spec.weeks);
                sim.motors = exercise(base, k, w, spec.weeks);
                let mut faults = Vec::new();
                if k == 0 && w == 0 && j == 0 {
                    faults.push(FaultPlan::StuckPotentiometer {
                        from: cycles / 4,
                        to: cycles / 4 + cycles * 15 / 100,
                    });
                }
                if Some(r) == aging && w > 0 {
                    faults.push(FaultPlan::LostFrames {
                        p: 0.002 * w as f64,
                        seed: sim.seed,
                    });
                    if w + 1 == spec.weeks {
                        faults.push(FaultPlan::BusOff {
                            from: cycles / 2,
                            to: cycles / 2 + 200,
                        });
                    }
                }
                let last_of_patient0 =
                    k == 0 && w + 1 == spec.weeks && j + 1 == spec.sessions_per_week;
                out.push(SessionPlan {
                    index: out.len(),
                    robot_id: robot_id(r),
                    patient_id: patient_id(k),
                    week: w,
                    start_ns: (start_s as u64) * 1_000_000_000,
                    seconds: spec.seconds,
                    sim,
                    true_params: true_params(&nominal, r),
                    faults,
                    cut: spec.cut_one && last_of_patient0,
                });
            }
        }
    }
    Ok(out)
}

/// Days since 1970-01-01 of a `YYYY-MM-DD` date (proleptic Gregorian).
pub fn days_from_date(s: &str) -> Result<i64, String> {
    let bad = || format!("date `{s}`: expected YYYY-MM-DD");
    let parts: Vec<&str> = s.split('-').collect();
    let [y, m, d] = parts.as_slice() else {
        return Err(bad());
    };
    let (y, m, d): (i64, i64, i64) = (
        y.parse().map_err(|_| bad())?,
        m.parse().map_err(|_| bad())?,
        d.parse().map_err(|_| bad())?,
    );
    if !(1..=12).contains(&m) || !(1..=31).contains(&d) || !(1970..=9999).contains(&y) {
        return Err(bad());
    }
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let mp = (m + 9) % 12;
    let doy = (153 * mp + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    Ok(era * 146_097 + doe - 719_468)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> FleetSpec {
        FleetSpec {
            robots: 2,
            patients: 3,
            weeks: 4,
            sessions_per_week: 2,
            seconds: 20.0,
            start_day: days_from_date("2026-01-05").unwrap(),
            seed: 1,
            cut_one: true,
        }
    }

    #[test]
    fn dates_are_civil_days() {
        assert_eq!(days_from_date("1970-01-01"), Ok(0));
        assert_eq!(days_from_date("2000-03-01"), Ok(11_017));
        // 2026-01-05 is a Monday: 1970-01-01 was a Thursday.
        assert_eq!((days_from_date("2026-01-05").unwrap() + 3) % 7, 0);
        assert_eq!(
            days_from_date("2026-13-01"),
            Err("date `2026-13-01`: expected YYYY-MM-DD".to_string())
        );
        assert_eq!(
            days_from_date("yesterday"),
            Err("date `yesterday`: expected YYYY-MM-DD".to_string())
        );
    }

    #[test]
    fn the_plan_covers_every_patient_week_with_one_cut_and_growing_faults() {
        let p = plan(&spec(), &SimConfig::default()).unwrap();
        assert_eq!(p.len(), 4 * 2 * 3);
        assert_eq!(p.iter().filter(|s| s.cut).count(), 1);
        let seeds: std::collections::BTreeSet<u64> = p.iter().map(|s| s.sim.seed).collect();
        assert_eq!(seeds.len(), p.len());
        // Patient 1's reach grows week by week.
        let reach: Vec<f64> = p
            .iter()
            .filter(|s| s.patient_id == "p001")
            .map(|s| s.sim.human.amplitude[0])
            .collect();
        assert!(reach.windows(2).all(|w| w[1] >= w[0]) && reach[0] < reach[reach.len() - 1]);
        // The aging robot loses more frames each week.
        let lost: Vec<f64> = p
            .iter()
            .filter(|s| s.robot_id == "r02")
            .flat_map(|s| s.faults.iter())
            .filter_map(|f| match f {
                FaultPlan::LostFrames { p, .. } => Some(*p),
                _ => None,
            })
            .collect();
        assert!(!lost.is_empty() && lost.windows(2).all(|w| w[1] >= w[0]));
        // Two robots with different true springs.
        assert_ne!(p[0].true_params.k_s, p[1].true_params.k_s);
        assert_eq!(
            plan(
                &FleetSpec {
                    robots: 0,
                    ..spec()
                },
                &SimConfig::default()
            )
            .err(),
            Some("robots, patients, weeks and sessions per week must be positive".to_string())
        );
    }
}
