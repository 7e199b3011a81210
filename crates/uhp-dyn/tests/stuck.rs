//! The stuck-sensor test (uhp_dyn::monitor) on the simulated robot: an
//! encoder, a potentiometer or the inclinometer frozen at its last reading is
//! flagged SENSOR_STUCK while frozen and cleared when it reads again; a
//! robot at rest, whose quantised readings legitimately repeat, and every
//! normal run are never flagged.
use uhp_dyn::monitor::Monitor;
use uhp_dyn::*;
use uhp_sim::*;

#[derive(Clone, Copy, Debug, PartialEq)]
enum Freeze {
    None,
    QM1,
    DA,
    Inclinometer,
}

struct Run {
    /// Sample index of each SENSOR_STUCK estimate.
    flagged: Vec<usize>,
    /// Stuck-channel bits seen.
    channels: u8,
    /// Estimates after warm-up carrying other UNTRUSTED bits.
    other_untrusted: usize,
}

const N: usize = 6000;
const FROM: usize = 2000;
const TO: usize = 3000;

fn run(cfg: SimConfig, freeze: Freeze, with_inclinometer: bool) -> Run {
    let mut sim = Simulator::new(uhp_kin::Model::default(), cfg).unwrap();
    let mut est = Estimator::new(uhp_kin::Model::default(), EstimatorConfig::default()).unwrap();
    let mut held: Option<Sample> = None;
    let mut r = Run {
        flagged: Vec::new(),
        channels: 0,
        other_untrusted: 0,
    };
    for k in 0..N {
        let mut s = sim.step().sample;
        if !with_inclinometer {
            s.inclinometer = None;
        }
        if (FROM..TO).contains(&k) {
            let h = *held.get_or_insert(s);
            match freeze {
                Freeze::None => {}
                Freeze::QM1 => s.q_m[0] = h.q_m[0],
                Freeze::DA => s.d_ab[0] = h.d_ab[0],
                Freeze::Inclinometer => s.inclinometer = h.inclinometer,
            }
        }
        let e = est.step(&s);
        if e.flags().contains(Flags::SENSOR_STUCK) {
            r.flagged.push(k);
            r.channels |= est.stuck_channels();
        }
        let other = Flags(Flags::UNTRUSTED.0 & !Flags::SENSOR_STUCK.0);
        if k >= 500 && e.flags().intersects(other) {
            r.other_untrusted += 1;
        }
    }
    r
}

fn moving() -> SimConfig {
    let mut c = SimConfig::default();
    c.human.enabled = true;
    c
}

#[test]
fn normal_runs_are_never_flagged() {
    for (name, cfg) in [
        ("default", SimConfig::default()),
        ("human", moving()),
        ("noise-free", {
            let mut c = moving();
            c.sensors.noise = false;
            c
        }),
        ("other seed", {
            let mut c = moving();
            c.seed = 7;
            c
        }),
        // A still start: every reading repeats while the smoothing settles.
        ("ramped start", {
            let mut c = moving();
            c.seed = 3;
            c.start_ramp = 1.0;
            c
        }),
    ] {
        for incl in [true, false] {
            let r = run(cfg, Freeze::None, incl);
            assert!(
                r.flagged.is_empty(),
                "{name} (inclinometer {incl}): {} false SENSOR_STUCK from sample {:?}",
                r.flagged.len(),
                r.flagged.first()
            );
        }
    }
}

#[test]
fn a_robot_at_rest_repeats_its_readings_unflagged() {
    // Drums held, no human, noise-free sensors: every reading repeats.
    let mut c = SimConfig::default();
    c.motors.amplitude = [0.0; 2];
    c.sensors.noise = false;
    let r = run(c, Freeze::None, true);
    assert!(r.flagged.is_empty(), "{:?}", r.flagged.first());
}

fn check_frozen(freeze: Freeze, with_inclinometer: bool, bits: u8, max_latency: usize) {
    let r = run(moving(), freeze, with_inclinometer);
    let first = *r.flagged.first().expect("never flagged");
    let last = *r.flagged.last().unwrap();
    let inside = r.flagged.iter().filter(|k| (FROM..TO).contains(*k)).count();
    eprintln!(
        "{freeze:?} (inclinometer {with_inclinometer}): flagged {} of {} frozen samples, first after {} ms, last at +{} ms",
        inside,
        TO - FROM,
        first - FROM,
        last as i64 - TO as i64
    );
    assert!(first >= FROM && last < TO + 2, "flagged outside the freeze");
    assert_eq!(r.channels, bits, "the frozen channel and only it");
    assert!(
        first - FROM <= max_latency,
        "detected after {} ms",
        first - FROM
    );
    // Once detected, flagged until the reading changes again.
    assert_eq!(inside, TO - first, "a gap in the flag");
}

#[test]
fn a_stuck_encoder_is_flagged_while_stuck() {
    check_frozen(Freeze::QM1, true, Monitor::Q_M[0], 150);
}

#[test]
fn a_stuck_potentiometer_is_flagged_while_stuck() {
    check_frozen(Freeze::DA, true, Monitor::D_AB[0], 150);
    // Without an inclinometer, against the motor-torque prediction.
    check_frozen(Freeze::DA, false, Monitor::D_AB[0], 300);
}

#[test]
fn a_stuck_inclinometer_is_flagged_while_stuck() {
    check_frozen(Freeze::Inclinometer, true, Monitor::INCLINOMETER, 150);
}
