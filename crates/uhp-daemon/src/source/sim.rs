//! The built-in simulated robot: `uhp_sim::sim::Simulator` at 1 kHz, each
//! step encoded by the DBC and the `[mapping]` into exactly the frames a real
//! UHP sends (SYNC, then the TPDOs in id order, spaced by their time on the
//! wire), stamped on the wall clock in whole microseconds (as candump keeps them).

use super::{realtime_ns, FrameFeed, SourceError};
use crate::config::BusConfig;
use crate::dbc::Dbc;
use crate::frame::CanFrame;
use crate::mapping::{Channel, Mapping, STATUSWORD_OPERATION_ENABLED};
use uhp_kin::Params;
use uhp_sim::sim::{SimConfig, Simulator};

pub struct SimFeed {
    sim: Simulator,
    dbc: Dbc,
    map: Mapping,
    values: Vec<f64>,
    queue: [CanFrame; 16],
    len: usize,
    idx: usize,
    /// Wall clock (us) at sample time 0, set at the first frame: frames are
    /// stamped when they are made, not when the simulator was built.
    t0_us: Option<u64>,
    counter: u32,
    counter_max: u32,
    sync: Option<usize>,
    bitrate: u32,
    clamped: u64,
}

impl SimFeed {
    pub fn new(
        params: Params,
        sim: SimConfig,
        dbc: Dbc,
        map: Mapping,
        bus: &BusConfig,
        bitrate: u32,
    ) -> Result<SimFeed, SourceError> {
        if (sim.sample_period * 1e6 - bus.period_us as f64).abs() > 1e-6 {
            return Err(SourceError::Sim(format!(
                "sim.sample_period {} s differs from bus.period_us {} us",
                sim.sample_period, bus.period_us
            )));
        }
        let sync = if bus.sync {
            Some(dbc.find(&bus.sync_counter).map(|(m, _)| m).ok_or_else(|| {
                SourceError::Sim(format!(
                    "bus.sync_counter `{}` is not in the DBC",
                    bus.sync_counter
                ))
            })?)
        } else {
            None
        };
        let model = uhp_kin::Model::new(params).map_err(|e| SourceError::Sim(e.to_string()))?;
        let sim = Simulator::new(model, sim).map_err(|e| SourceError::Sim(e.to_string()))?;
        let mut values = vec![0.0; dbc.slots()];
        for (m, slot) in map.statusword.iter().flatten() {
            let _ = m;
            values[*slot] = STATUSWORD_OPERATION_ENABLED as f64;
        }
        Ok(SimFeed {
            sim,
            values,
            dbc,
            map,
            queue: [CanFrame::default(); 16],
            len: 0,
            idx: 0,
            t0_us: None,
            counter: 0,
            counter_max: bus.sync_counter_max,
            sync,
            bitrate,
            clamped: 0,
        })
    }

    fn set(&mut self, c: Channel, si: f64) {
        if let Some(l) = self.map.get(c) {
            self.values[l.slot] = l.to_physical(si);
        }
    }

    fn step(&mut self) {
        let s = self.sim.step().sample;
        self.set(Channel::QM1, s.q_m[0]);
        self.set(Channel::QM2, s.q_m[1]);
        self.set(Channel::DA, s.d_ab[0]);
        self.set(Channel::DB, s.d_ab[1]);
        if let Some(t) = s.tau_m {
            self.set(Channel::Tau1, t[0]);
            self.set(Channel::Tau2, t[1]);
            for (l, tj) in self.map.torque_other.iter().zip(t) {
                if let Some(l) = l {
                    self.values[l.slot] = l.to_physical(tj);
                }
            }
        }
        if let Some([r, p]) = s.inclinometer {
            self.set(Channel::Roll, r);
            self.set(Channel::Pitch, p);
        }
        if let Some([x, y, z]) = s.f_cn {
            self.set(Channel::Fx, x);
            self.set(Channel::Fy, y);
            self.set(Channel::Fz, z);
        }
        let t_us = (s.t * 1e6).round() as u64;
        let t0_us = *self
            .t0_us
            .get_or_insert_with(|| (realtime_ns() / 1000).saturating_sub(t_us));
        let mut t_ns = (t0_us + t_us) * 1000;
        self.len = 0;
        self.idx = 0;
        if let Some(mi) = self.sync {
            self.counter = if self.counter >= self.counter_max {
                1
            } else {
                self.counter + 1
            };
            let slot = self.dbc.messages[mi].signals[0].slot;
            self.values[slot] = self.counter as f64;
            self.push(mi, &mut t_ns);
        }
        for mi in 0..self.dbc.messages.len() {
            if self.map.expected & (1 << mi) != 0 && Some(mi) != self.sync {
                self.push(mi, &mut t_ns);
            }
        }
    }

    fn push(&mut self, mi: usize, t_ns: &mut u64) {
        let (f, clamped) = self.dbc.encode(mi, &self.values, *t_ns);
        self.clamped += clamped as u64;
        let wire = CanFrame::wire_time_ns(f.dlc, f.extended, self.bitrate);
        *t_ns += wire.div_ceil(1000) * 1000;
        if self.len < self.queue.len() {
            self.queue[self.len] = f;
            self.len += 1;
        }
    }
}

impl FrameFeed for SimFeed {
    fn next_frame(&mut self) -> Option<Result<CanFrame, &'static str>> {
        if self.idx >= self.len {
            self.step();
        }
        let f = self.queue[self.idx];
        self.idx += 1;
        Some(Ok(f))
    }

    fn encode_clamped(&self) -> u64 {
        self.clamped
    }

    fn describe(&self) -> String {
        format!("simulated robot (seed {})", self.sim.config().seed)
    }
}

#[cfg(all(test, feature = "publish"))]
mod tests {
    use super::*;
    use crate::config::Config;

    /// The first frame is stamped when it is made: a simulator built and
    /// left waiting (the daemon opens its outputs in between) does not
    /// stamp its frames in the past.
    #[test]
    fn the_frame_clock_starts_at_the_first_frame() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/sim.toml");
        let p = crate::daemon::Pipeline::new(Config::load(&path).unwrap()).unwrap();
        let mut feed = p.sim_feed().unwrap();
        std::thread::sleep(std::time::Duration::from_millis(200));
        let before = realtime_ns();
        let f = feed.next_frame().unwrap().unwrap();
        let after = realtime_ns();
        // Whole microseconds: up to 1 us before `before`.
        assert!(
            f.t_ns + 1_000 >= before && f.t_ns <= after,
            "first frame stamped {} ms from when it was made",
            (f.t_ns as f64 - before as f64) / 1e6
        );
    }
}
