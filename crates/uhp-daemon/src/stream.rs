//! What a process forwarding the daemon's estimates (uhp-view, uhp-bridge)
//! does with their sequence numbers: [`Decimation`] (which estimates to
//! forward) and [`SequenceWatch`] (losses and daemon restarts).

/// A forwarding rate that is not a positive finite number at most the
/// cycle rate.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[error("rate {rate} Hz: must be finite, positive and at most the cycle rate {cycle_hz} Hz")]
pub struct RateError {
    pub rate: f64,
    pub cycle_hz: f64,
}

/// Which estimates go out: every `every`-th cycle by sequence number, so a
/// receiver sees a fixed stride it can check for gaps.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Decimation {
    pub every: u64,
}

impl Decimation {
    /// `rate_hz` out of `cycle_hz` (both per second of the frame clock),
    /// rounded to the nearest whole stride.
    pub fn new(cycle_hz: f64, rate_hz: f64) -> Result<Decimation, RateError> {
        if !(rate_hz.is_finite() && rate_hz > 0.0 && rate_hz <= cycle_hz * (1.0 + 1e-9)) {
            return Err(RateError {
                rate: rate_hz,
                cycle_hz,
            });
        }
        Ok(Decimation {
            every: ((cycle_hz / rate_hz).round() as u64).max(1),
        })
    }

    pub fn keep(&self, sequence: u64) -> bool {
        sequence.is_multiple_of(self.every)
    }
}

/// What the estimate sequence numbers tell: estimates that did not arrive
/// (an iceoryx2 buffer overflowed: the oldest were dropped) and daemon
/// restarts (the sequence starts again from 0).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SequenceWatch {
    last: Option<u64>,
    pub received: u64,
    pub lost: u64,
    pub restarts: u64,
}

impl SequenceWatch {
    pub fn on(&mut self, sequence: u64) {
        match self.last {
            Some(l) if sequence > l => self.lost += sequence - l - 1,
            Some(_) => self.restarts += 1,
            None => {}
        }
        self.last = Some(sequence);
        self.received += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimation_is_a_whole_stride_of_the_cycle_rate() {
        assert_eq!(Decimation::new(1000.0, 100.0).unwrap().every, 10);
        assert_eq!(Decimation::new(1000.0, 1000.0).unwrap().every, 1);
        assert_eq!(Decimation::new(1000.0, 300.0).unwrap().every, 3);
        let d = Decimation::new(1000.0, 100.0).unwrap();
        let kept: Vec<u64> = (0..35).filter(|s| d.keep(*s)).collect();
        assert_eq!(kept, [0, 10, 20, 30]);
        for bad in [0.0, -5.0, f64::NAN, f64::INFINITY, 2000.0] {
            assert!(Decimation::new(1000.0, bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn sequence_watch_counts_losses_and_restarts() {
        let mut w = SequenceWatch::default();
        for s in [0, 1, 2, 5, 6, 0, 1] {
            w.on(s);
        }
        assert_eq!((w.received, w.lost, w.restarts), (7, 2, 1));
    }
}
