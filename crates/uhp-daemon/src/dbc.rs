//! CAN database: the DBC file parsed once (can-dbc) into flat decode/encode
//! tables. Decoding writes physical values into a preallocated slot array:
//! no allocation per frame.

use crate::frame::CanFrame;
use std::collections::HashMap;
use std::path::Path;

#[derive(Debug, thiserror::Error)]
pub enum DbcError {
    #[error("cannot read DBC file {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("DBC file {path} does not parse: {message}")]
    Parse { path: String, message: String },
    #[error("DBC message {message}: {problem}")]
    Invalid { message: String, problem: String },
}

/// One signal, ready for bit extraction.
#[derive(Clone, Debug)]
pub struct SignalSpec {
    pub name: String,
    pub start_bit: u32,
    pub size: u32,
    pub little_endian: bool,
    pub signed: bool,
    pub factor: f64,
    pub offset: f64,
    /// Physical range from the DBC; `None` when the DBC gives [0|0].
    pub range: Option<(f64, f64)>,
    pub unit: String,
    /// Index into the slot array of decoded values.
    pub slot: usize,
}

/// One message of the DBC.
#[derive(Clone, Debug)]
pub struct MessageSpec {
    pub name: String,
    pub id: u32,
    pub extended: bool,
    pub dlc: u8,
    pub signals: Vec<SignalSpec>,
}

/// What decoding one frame gave.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Decoded {
    /// Every signal decoded; `out_of_range` of them were outside the DBC range
    /// (their slots hold NaN).
    Ok { message: usize, out_of_range: u32 },
    /// An id the DBC does not know.
    Unknown,
    /// A known id with the wrong data length (truncated or padded frame).
    WrongDlc { message: usize },
    /// A remote request on a known id: carries no data.
    Remote { message: usize },
    /// An error frame: not decoded here.
    ErrorFrame,
}

#[derive(Clone, Debug)]
pub struct Dbc {
    pub messages: Vec<MessageSpec>,
    slots: usize,
    by_id: HashMap<(u32, bool), usize>,
}

impl Dbc {
    pub fn load(path: &Path) -> Result<Dbc, DbcError> {
        let text = std::fs::read_to_string(path).map_err(|source| DbcError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Dbc::parse(&text).map_err(|e| match e {
            DbcError::Parse { message, .. } => DbcError::Parse {
                path: path.display().to_string(),
                message,
            },
            other => other,
        })
    }

    pub fn parse(text: &str) -> Result<Dbc, DbcError> {
        let dbc = can_dbc::Dbc::try_from(text).map_err(|e| DbcError::Parse {
            path: "<text>".into(),
            message: parse_error(&e),
        })?;
        let mut messages = Vec::new();
        let mut slots = 0;
        let mut by_id = HashMap::new();
        for m in &dbc.messages {
            let (id, extended) = match m.id {
                can_dbc::MessageId::Standard(i) => (i as u32, false),
                can_dbc::MessageId::Extended(i) => (i, true),
            };
            let invalid = |problem: String| DbcError::Invalid {
                message: m.name.clone(),
                problem,
            };
            if m.size > 8 {
                return Err(invalid(format!(
                    "size {} exceeds 8 bytes (CAN FD is not supported)",
                    m.size
                )));
            }
            let mut signals = Vec::new();
            for s in &m.signals {
                if !matches!(s.multiplexer_indicator, can_dbc::MultiplexIndicator::Plain) {
                    return Err(invalid(format!(
                        "signal {} is multiplexed (not supported)",
                        s.name
                    )));
                }
                if s.size == 0 || s.size > 64 {
                    return Err(invalid(format!("signal {} has size {}", s.name, s.size)));
                }
                let little_endian = matches!(s.byte_order, can_dbc::ByteOrder::LittleEndian);
                let spec = SignalSpec {
                    name: s.name.clone(),
                    start_bit: s.start_bit as u32,
                    size: s.size as u32,
                    little_endian,
                    signed: matches!(s.value_type, can_dbc::ValueType::Signed),
                    factor: s.factor,
                    offset: s.offset,
                    range: {
                        let (lo, hi) = (num(&s.min), num(&s.max));
                        if lo == 0.0 && hi == 0.0 {
                            None
                        } else {
                            Some((lo, hi))
                        }
                    },
                    unit: s.unit.clone(),
                    slot: slots,
                };
                if !(spec.factor.is_finite() && spec.factor != 0.0 && spec.offset.is_finite()) {
                    return Err(invalid(format!(
                        "signal {} has factor {} offset {}",
                        s.name, s.factor, s.offset
                    )));
                }
                if let Some((lo, hi)) = spec.range {
                    if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                        return Err(invalid(format!(
                            "signal {} has range [{lo}|{hi}]: min must not exceed max",
                            s.name
                        )));
                    }
                }
                let (lo, hi) = bit_span(&spec);
                if lo < 0 || hi >= 8 * m.size as i64 {
                    return Err(invalid(format!(
                        "signal {} does not fit in the {}-byte message",
                        s.name, m.size
                    )));
                }
                let bits = bits_of(&spec);
                if let Some(other) = signals.iter().find(|o: &&SignalSpec| {
                    u64::from_le_bytes(bits_of(o)) & u64::from_le_bytes(bits) != 0
                }) {
                    return Err(invalid(format!(
                        "signals {} and {} share bits",
                        other.name, s.name
                    )));
                }
                slots += 1;
                signals.push(spec);
            }
            if by_id.insert((id, extended), messages.len()).is_some() {
                return Err(invalid(format!("id {id:#x} defined twice")));
            }
            messages.push(MessageSpec {
                name: m.name.clone(),
                id,
                extended,
                dlc: m.size as u8,
                signals,
            });
        }
        Ok(Dbc {
            messages,
            slots,
            by_id,
        })
    }

    /// Number of value slots (one per signal).
    pub fn slots(&self) -> usize {
        self.slots
    }

    pub fn message_index(&self, id: u32, extended: bool) -> Option<usize> {
        self.by_id.get(&(id, extended)).copied()
    }

    /// `MESSAGE.signal` to (message index, slot).
    pub fn find(&self, reference: &str) -> Option<(usize, usize)> {
        let (m, s) = reference.split_once('.')?;
        let mi = self.messages.iter().position(|x| x.name == m)?;
        let sig = self.messages[mi].signals.iter().find(|x| x.name == s)?;
        Some((mi, sig.slot))
    }

    pub fn signal(&self, slot: usize) -> Option<(&MessageSpec, &SignalSpec)> {
        self.messages
            .iter()
            .find_map(|m| m.signals.iter().find(|s| s.slot == slot).map(|s| (m, s)))
    }

    /// Decode `frame` into `values` (indexed by slot). Slots of other messages
    /// are left untouched.
    pub fn decode(&self, frame: &CanFrame, values: &mut [f64]) -> Decoded {
        if frame.error {
            return Decoded::ErrorFrame;
        }
        let Some(mi) = self.message_index(frame.id, frame.extended) else {
            return Decoded::Unknown;
        };
        let m = &self.messages[mi];
        if frame.rtr {
            return Decoded::Remote { message: mi };
        }
        if frame.dlc != m.dlc {
            return Decoded::WrongDlc { message: mi };
        }
        let mut out_of_range = 0;
        for s in &m.signals {
            let v = s.physical(extract(s, &frame.data));
            let ok = match s.range {
                Some((lo, hi)) => {
                    let tol = 1e-9 * lo.abs().max(hi.abs()).max(1.0);
                    v >= lo - tol && v <= hi + tol
                }
                None => true,
            };
            if ok {
                values[s.slot] = v;
            } else {
                values[s.slot] = f64::NAN;
                out_of_range += 1;
            }
        }
        Decoded::Ok {
            message: mi,
            out_of_range,
        }
    }

    /// Encode message `mi` from physical values by slot. Values are rounded to
    /// the signal's resolution and clamped to its integer type; returns the
    /// frame and how many values had to be clamped (or were NaN).
    pub fn encode(&self, mi: usize, values: &[f64], t_ns: u64) -> (CanFrame, u32) {
        let m = &self.messages[mi];
        let mut data = [0u8; 8];
        let mut clamped = 0;
        for s in &m.signals {
            let (raw, c) = s.raw_from_physical(values[s.slot]);
            clamped += c as u32;
            insert(s, &mut data, raw);
        }
        let frame = CanFrame {
            t_ns,
            id: m.id,
            extended: m.extended,
            rtr: false,
            error: false,
            dlc: m.dlc,
            data,
        };
        (frame, clamped)
    }
}

impl SignalSpec {
    fn physical(&self, raw: u64) -> f64 {
        let r = if self.signed {
            let shift = 64 - self.size;
            (((raw << shift) as i64) >> shift) as f64
        } else {
            raw as f64
        };
        r * self.factor + self.offset
    }

    fn raw_from_physical(&self, v: f64) -> (u64, bool) {
        let (lo, hi) = if self.signed {
            (
                -(2f64.powi(self.size as i32 - 1)),
                2f64.powi(self.size as i32 - 1) - 1.0,
            )
        } else {
            (0.0, 2f64.powi(self.size as i32) - 1.0)
        };
        if v.is_nan() {
            return (0, true);
        }
        let r = ((v - self.offset) / self.factor).round();
        let clamped = r < lo || r > hi;
        let r = r.clamp(lo, hi);
        let mask = if self.size == 64 {
            u64::MAX
        } else {
            (1u64 << self.size) - 1
        };
        let bits = if self.signed {
            (r as i64) as u64
        } else {
            r as u64
        };
        (bits & mask, clamped)
    }
}

/// A parser error as one line: `line:column: what was expected` (the
/// parser's own text is a multi-line excerpt, or a debug dump of its rules).
fn parse_error(e: &dyn std::fmt::Display) -> String {
    let t = e.to_string();
    let at = t
        .lines()
        .find_map(|l| l.trim().strip_prefix("--> "))
        .map(str::trim);
    let what = t
        .lines()
        .find_map(|l| l.trim().strip_prefix("= "))
        .or_else(|| t.lines().next())
        .unwrap_or("")
        .trim();
    match at {
        Some(at) => format!("at line:column {at}: {what}"),
        None => what.to_string(),
    }
}

fn num(v: &can_dbc::NumericValue) -> f64 {
    match *v {
        can_dbc::NumericValue::Uint(u) => u as f64,
        can_dbc::NumericValue::Int(i) => i as f64,
        can_dbc::NumericValue::Double(d) => d,
    }
}

/// Bit positions covered, in little-endian (Intel) numbering of a u64.
fn bit_span(s: &SignalSpec) -> (i64, i64) {
    if s.little_endian {
        (s.start_bit as i64, s.start_bit as i64 + s.size as i64 - 1)
    } else {
        // Motorola: start bit is the MSB in sawtooth numbering.
        let msb_be = (s.start_bit / 8) * 8 + (7 - s.start_bit % 8);
        let lsb_be = msb_be as i64 + s.size as i64 - 1;
        (msb_be as i64, lsb_be)
    }
}

/// The bits of the payload a signal occupies.
fn bits_of(s: &SignalSpec) -> [u8; 8] {
    let mut d = [0u8; 8];
    insert(s, &mut d, u64::MAX);
    d
}

fn extract(s: &SignalSpec, data: &[u8; 8]) -> u64 {
    let mask = if s.size == 64 {
        u64::MAX
    } else {
        (1u64 << s.size) - 1
    };
    if s.little_endian {
        (u64::from_le_bytes(*data) >> s.start_bit) & mask
    } else {
        let msb_be = (s.start_bit / 8) * 8 + (7 - s.start_bit % 8);
        let lsb_be = msb_be + s.size - 1;
        (u64::from_be_bytes(*data) >> (63 - lsb_be)) & mask
    }
}

fn insert(s: &SignalSpec, data: &mut [u8; 8], raw: u64) {
    let mask = if s.size == 64 {
        u64::MAX
    } else {
        (1u64 << s.size) - 1
    };
    if s.little_endian {
        let mut w = u64::from_le_bytes(*data);
        w &= !(mask << s.start_bit);
        w |= (raw & mask) << s.start_bit;
        *data = w.to_le_bytes();
    } else {
        let msb_be = (s.start_bit / 8) * 8 + (7 - s.start_bit % 8);
        let shift = 63 - (msb_be + s.size - 1);
        let mut w = u64::from_be_bytes(*data);
        w &= !(mask << shift);
        w |= (raw & mask) << shift;
        *data = w.to_be_bytes();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn profile() -> Dbc {
        Dbc::parse(include_str!("../../../config/uhp.dbc")).unwrap()
    }

    #[test]
    fn profile_has_the_issue_table() {
        let d = profile();
        let ids: Vec<u32> = d.messages.iter().map(|m| m.id).collect();
        assert_eq!(ids, [0x080, 0x181, 0x182, 0x281, 0x282, 0x190, 0x1A0]);
        let dlcs: Vec<u8> = d.messages.iter().map(|m| m.dlc).collect();
        assert_eq!(dlcs, [1, 8, 8, 8, 8, 4, 6]);
    }

    #[test]
    fn little_endian_signed_fields_decode() {
        let d = profile();
        let mut v = vec![0.0; d.slots()];
        let mut data = [0u8; 8];
        data[..4].copy_from_slice(&(-123456i32).to_le_bytes());
        data[4..].copy_from_slice(&(2500i32).to_le_bytes());
        let f = CanFrame {
            id: 0x181,
            dlc: 8,
            data,
            ..Default::default()
        };
        assert_eq!(
            d.decode(&f, &mut v),
            Decoded::Ok {
                message: 1,
                out_of_range: 0
            }
        );
        let (_, pos) = d.find("DRIVE1_TPDO1.position_actual").unwrap();
        let (_, cur) = d.find("DRIVE1_TPDO1.current_actual_avg").unwrap();
        assert_eq!(v[pos], -123456.0);
        assert_eq!(v[cur], 2500.0);
    }

    #[test]
    fn encode_decode_round_trip_and_range() {
        let d = profile();
        let (mi, roll) = d.find("INCLINOMETER_TPDO1.roll").unwrap();
        let (_, pitch) = d.find("INCLINOMETER_TPDO1.pitch").unwrap();
        let mut v = vec![0.0; d.slots()];
        v[roll] = -12.34;
        v[pitch] = 95.0; // beyond the DBC range [-90|90]
        let (f, clamped) = d.encode(mi, &v, 7);
        assert_eq!(clamped, 0);
        assert_eq!(f.payload(), &[0x2E, 0xFB, 0x1C, 0x25]);
        let mut w = vec![0.0; d.slots()];
        assert_eq!(
            d.decode(&f, &mut w),
            Decoded::Ok {
                message: mi,
                out_of_range: 1
            }
        );
        assert!((w[roll] + 12.34).abs() < 1e-12);
        assert!(w[pitch].is_nan());
    }

    #[test]
    fn motorola_signal_round_trips() {
        let text = "VERSION \"\"\n\nNS_ :\n\nBS_:\n\nBU_: A\n\nBO_ 256 M: 8 A\n SG_ s : 7|16@0- (1,0) [0|0] \"\" A\n";
        let d = Dbc::parse(text).unwrap();
        let mut v = vec![0.0; 1];
        v[0] = -2.0;
        let (f, _) = d.encode(0, &v, 0);
        assert_eq!(&f.data[..2], &[0xFF, 0xFE]);
        let mut w = vec![0.0; 1];
        d.decode(&f, &mut w);
        assert_eq!(w[0], -2.0);
    }

    #[test]
    fn nonsense_is_refused_with_a_message() {
        let head = "VERSION \"\"\n\nNS_ :\n\nBS_:\n\nBU_: A\n\n";
        for (body, want) in [
            (
                "BO_ 256 M: 8 A\n SG_ s : 0|16@1- (1,0) [10|-10] \"\" A\n",
                "signal s has range [10|-10]: min must not exceed max",
            ),
            (
                "BO_ 256 M: 8 A\n SG_ a : 0|64@1- (1,0) [0|0] \"\" A\n SG_ b : 8|8@1+ (1,0) [0|0] \"\" A\n",
                "signals a and b share bits",
            ),
            (
                "BO_ 256 M: 8 A\n SG_ a : 7|16@0- (1,0) [0|0] \"\" A\n SG_ b : 0|8@1+ (1,0) [0|0] \"\" A\n",
                "signals a and b share bits",
            ),
        ] {
            let e = Dbc::parse(&format!("{head}{body}")).unwrap_err();
            assert!(
                matches!(&e, DbcError::Invalid { message, problem } if message == "M" && problem == want),
                "{body}: {e}"
            );
        }
        // Motorola and Intel signals side by side that do not overlap.
        let ok = "BO_ 256 M: 8 A\n SG_ a : 7|16@0- (1,0) [0|0] \"\" A\n SG_ b : 16|8@1+ (1,0) [0|0] \"\" A\n";
        Dbc::parse(&format!("{head}{ok}")).unwrap();
        // A syntax error is one line with its position, not a debug dump.
        let e = Dbc::parse(&format!("{head}BO_ 256 M: 8 A\n SG_ s 0|16@1- (1,0)\n"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("at line:column 10:") && !e.contains('\n'), "{e}");
    }

    #[test]
    fn wrong_dlc_unknown_and_remote_are_reported() {
        let d = profile();
        let mut v = vec![0.0; d.slots()];
        let short = CanFrame::data(0, 0x181, &[1, 2, 3]);
        assert_eq!(d.decode(&short, &mut v), Decoded::WrongDlc { message: 1 });
        assert_eq!(
            d.decode(&CanFrame::data(0, 0x555, &[0; 8]), &mut v),
            Decoded::Unknown
        );
        let mut r = CanFrame::data(0, 0x190, &[]);
        r.rtr = true;
        assert_eq!(d.decode(&r, &mut v), Decoded::Remote { message: 5 });
    }
}
