//! DBC signals to estimator channels, with the unit conversions of
//! `[mapping]`. Decoding (bus -> SI) and encoding (SI -> bus, for the
//! simulated robot) use the same linear maps, so they cannot drift apart.

use crate::config::{MappingConfig, TorqueSource};
use crate::dbc::Dbc;
use std::f64::consts::PI;

/// Estimator input channels, in SI units.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(usize)]
pub enum Channel {
    QM1,
    QM2,
    DA,
    DB,
    Tau1,
    Tau2,
    Roll,
    Pitch,
    Fx,
    Fy,
    Fz,
}
pub const CHANNELS: usize = 11;

/// si = physical * scale + offset, physical being the DBC value.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Linear {
    pub message: usize,
    pub slot: usize,
    pub scale: f64,
    pub offset: f64,
}

impl Linear {
    pub fn to_si(&self, physical: f64) -> f64 {
        physical * self.scale + self.offset
    }
    pub fn to_physical(&self, si: f64) -> f64 {
        (si - self.offset) / self.scale
    }
}

#[derive(Debug, thiserror::Error)]
#[error("mapping: `{key}` refers to `{signal}`, which is not a signal of the DBC")]
pub struct MappingError {
    pub key: String,
    pub signal: String,
}

/// The resolved mapping.
#[derive(Clone, Debug)]
pub struct Mapping {
    pub channels: [Option<Linear>; CHANNELS],
    /// The other torque signal (not used for estimation; the simulated robot
    /// fills it so the frame carries what a drive would send).
    pub torque_other: [Option<Linear>; 2],
    /// Statusword slots (bit 3 = fault).
    pub statusword: [Option<(usize, usize)>; 2],
    /// Messages that carry at least one estimator channel, as a bit mask.
    pub expected: u64,
    pub has_inclinometer: bool,
    pub has_force: bool,
}

impl Mapping {
    pub fn resolve(m: &MappingConfig, dbc: &Dbc) -> Result<Mapping, MappingError> {
        let find = |key: &str, signal: &str| {
            dbc.find(signal).ok_or_else(|| MappingError {
                key: format!("mapping.{key}"),
                signal: signal.to_string(),
            })
        };
        let lin =
            |key: &str, signal: &str, scale: f64, offset: f64| -> Result<Linear, MappingError> {
                let (message, slot) = find(key, signal)?;
                Ok(Linear {
                    message,
                    slot,
                    scale,
                    offset,
                })
            };
        let mut ch: [Option<Linear>; CHANNELS] = [None; CHANNELS];
        let enc = 2.0 * PI / m.encoder_increments_per_rev;
        for j in 0..2 {
            ch[Channel::QM1 as usize + j] = Some(lin(
                "position",
                &m.position[j],
                enc,
                -m.encoder_zero[j] * enc,
            )?);
            let pot = m.pot_mm_per_mv * 1e-3;
            ch[Channel::DA as usize + j] = Some(lin(
                "potentiometer",
                &m.potentiometer[j],
                pot,
                -m.pot_offset_mm[j] * 1e-3,
            )?);
        }
        let current = [
            lin("current", &m.current[0], m.torque_per_ma, 0.0)?,
            lin("current", &m.current[1], m.torque_per_ma, 0.0)?,
        ];
        let per_mille = m.rated_torque_nm / 1000.0;
        let actual = [
            lin("torque_actual", &m.torque_actual[0], per_mille, 0.0)?,
            lin("torque_actual", &m.torque_actual[1], per_mille, 0.0)?,
        ];
        let (used, other) = match m.torque_source {
            TorqueSource::Current => (current, actual),
            TorqueSource::TorqueActual => (actual, current),
        };
        ch[Channel::Tau1 as usize] = Some(used[0]);
        ch[Channel::Tau2 as usize] = Some(used[1]);
        for (i, s) in m.inclinometer.iter().enumerate() {
            ch[Channel::Roll as usize + i] =
                Some(lin("inclinometer", s, m.inclinometer_rad_per_unit, 0.0)?);
        }
        for (i, s) in m.force.iter().enumerate() {
            ch[Channel::Fx as usize + i] = Some(lin("force", s, m.force_n_per_unit, 0.0)?);
        }
        let statusword = [
            Some(find("statusword", &m.statusword[0])?),
            Some(find("statusword", &m.statusword[1])?),
        ];
        let mut expected = 0u64;
        for c in ch.iter().flatten() {
            expected |= 1 << c.message;
        }
        Ok(Mapping {
            channels: ch,
            torque_other: [Some(other[0]), Some(other[1])],
            statusword,
            expected,
            has_inclinometer: !m.inclinometer.is_empty(),
            has_force: !m.force.is_empty(),
        })
    }

    pub fn get(&self, c: Channel) -> Option<&Linear> {
        self.channels[c as usize].as_ref()
    }
}

/// CiA 402 statusword bit 3: fault.
pub const STATUSWORD_FAULT: u16 = 1 << 3;
/// What the simulated drives report: operation enabled, voltage enabled, remote.
pub const STATUSWORD_OPERATION_ENABLED: u16 = 0x0237;
