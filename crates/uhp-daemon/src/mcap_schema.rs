//! The MCAP log's record layouts: topics, the ros2msg schemas and their CDR
//! encoding and decoding, for raw CAN frames, estimates and diagnostics
//! (Foxglove and the Python `mcap-ros2-support` decoder read them with no
//! generated code; the live view sends the same bytes). The writer is
//! [`crate::mcap_writer`], the reader [`crate::mcap_read`].

use crate::cdr;
use crate::diag::{Counters, Diagnostics};
use crate::frame::CanFrame;
use crate::payload::{CycleHeader, EstimateMessage};
use uhp_dyn::record::{Field, Value, ValueMut};
use uhp_dyn::Estimate;

pub const TOPIC_CAN: &str = "/uhp/can";
pub const TOPIC_ESTIMATE: &str = "/uhp/estimate";
pub const TOPIC_DIAGNOSTICS: &str = "/uhp/diagnostics";
pub const SCHEMA_CAN: &str = "uhp_msgs/msg/CanFrame";
pub const SCHEMA_ESTIMATE: &str = "uhp_msgs/msg/Estimate";
pub const SCHEMA_DIAGNOSTICS: &str = "uhp_msgs/msg/Diagnostics";

pub const CAN_FRAME_MSG: &str = "\
# One classic CAN frame as received (enough to replay the bus bit for bit).
uint64 t_ns      # receive time, ns since the Unix epoch
uint32 id        # 11/29-bit identifier; error class bits for an error frame
bool extended
bool rtr
bool error
uint8 dlc
uint8[8] data
";

/// The estimate message's fields: the iceoryx2 payload's header and estimate
/// fields (`CycleHeader::FIELDS`, `Estimate::FIELDS`), flattened, without
/// the estimate's `reserved` word.
fn logged(f: &Field) -> bool {
    f.name != "reserved"
}

/// ros2msg text of the estimate message, generated from the payload's field tables.
pub fn estimate_msg() -> String {
    let mut s = String::from("# One estimate per cycle: the iceoryx2 payload, flattened.\n");
    for f in CycleHeader::FIELDS.iter().chain(&Estimate::FIELDS) {
        if !logged(f) {
            continue;
        }
        let t = f.elem.c_name();
        if f.count == 1 {
            s += &format!("{t} {}\n", f.name);
        } else {
            s += &format!("{t}[{}] {}\n", f.count, f.name);
        }
    }
    s
}

/// The counters in a fixed order: one table for schema and encoding.
pub const N_COUNTERS: usize = 32;

pub fn counter_fields(c: &Counters) -> [(&'static str, u64); N_COUNTERS] {
    [
        ("frames", c.frames),
        ("frames_decoded", c.frames_decoded),
        ("unknown_id", c.unknown_id),
        ("wrong_dlc", c.wrong_dlc),
        ("remote_frames", c.remote_frames),
        ("out_of_range_values", c.out_of_range_values),
        ("error_frames", c.error_frames),
        ("malformed_input", c.malformed_input),
        ("duplicates", c.duplicates),
        ("late_frames", c.late_frames),
        ("outside_cycle", c.outside_cycle),
        ("sync_frames", c.sync_frames),
        ("lost_sync", c.lost_sync),
        ("cycles", c.cycles),
        ("cycles_incomplete", c.cycles_incomplete),
        ("cycles_timeout", c.cycles_timeout),
        ("missing_messages", c.missing_messages),
        ("stale_messages", c.stale_messages),
        ("silent_events", c.silent_events),
        ("drive_faults", c.drive_faults),
        ("time_backwards", c.time_backwards),
        ("log_dropped", c.log_dropped),
        ("published", c.published),
        ("publish_errors", c.publish_errors),
        ("untrusted_estimates", c.untrusted_estimates),
        ("stuck_sensor", c.stuck_sensor),
        ("encode_clamped", c.encode_clamped),
        ("bus_off", c.error_classes[6]),
        ("bus_error", c.error_classes[7]),
        ("stderr_lost_lines", c.stderr_lost_lines),
        ("subscriber_lost", c.subscriber_lost),
        ("diagnostics_publish_errors", c.diagnostics_publish_errors),
    ]
}

pub fn diagnostics_msg() -> String {
    let mut s = String::from("# Daemon diagnostics, once a second.\nuint64 t_ns\n");
    for (name, _) in counter_fields(&Counters::default()) {
        s += &format!("uint64 {name}\n");
    }
    s += "uint64[9] error_classes   # tx_timeout lost_arbitration controller protocol transceiver no_ack bus_off bus_error restarted\n\
uint32 cycle_flags_seen\nuint32 estimate_flags_seen\nuint32 subscribers\nbool bus_silent\nfloat64 progress\n";
    s
}

pub fn encode_frame(buf: &mut Vec<u8>, f: &CanFrame) {
    let mut w = cdr::Writer::new(buf);
    w.u64(f.t_ns);
    w.u32(f.id);
    w.bool(f.extended);
    w.bool(f.rtr);
    w.bool(f.error);
    w.u8(f.dlc);
    for b in f.data {
        w.u8(b);
    }
}

pub fn decode_frame(data: &[u8]) -> Result<CanFrame, cdr::CdrError> {
    let mut r = cdr::Reader::new(data)?;
    let mut f = CanFrame {
        t_ns: r.u64()?,
        id: r.u32()?,
        extended: r.bool()?,
        rtr: r.bool()?,
        error: r.bool()?,
        dlc: r.u8()?,
        data: [0; 8],
    };
    for b in f.data.iter_mut() {
        *b = r.u8()?;
    }
    Ok(f)
}

fn put(w: &mut cdr::Writer<'_>, v: Value<'_>) {
    match v {
        Value::F64(x) => x.iter().for_each(|x| w.f64(*x)),
        Value::U64(x) => x.iter().for_each(|x| w.u64(*x)),
        Value::U32(x) => x.iter().for_each(|x| w.u32(*x)),
        Value::I32(x) => x.iter().for_each(|x| w.i32(*x)),
    }
}

fn get(r: &mut cdr::Reader<'_>, v: ValueMut<'_>) -> Result<(), cdr::CdrError> {
    match v {
        ValueMut::F64(x) => x.iter_mut().try_for_each(|x| {
            *x = r.f64()?;
            Ok(())
        }),
        ValueMut::U64(x) => x.iter_mut().try_for_each(|x| {
            *x = r.u64()?;
            Ok(())
        }),
        ValueMut::U32(x) => x.iter_mut().try_for_each(|x| {
            *x = r.u32()?;
            Ok(())
        }),
        ValueMut::I32(x) => x.iter_mut().try_for_each(|x| {
            *x = r.i32()?;
            Ok(())
        }),
    }
}

pub fn encode_estimate(buf: &mut Vec<u8>, m: &EstimateMessage) {
    let mut w = cdr::Writer::new(buf);
    for (f, v) in CycleHeader::FIELDS.iter().zip(m.header.values()) {
        debug_assert!(logged(f));
        put(&mut w, v);
    }
    for (f, v) in Estimate::FIELDS.iter().zip(m.estimate.values()) {
        if logged(f) {
            put(&mut w, v);
        }
    }
}

pub fn decode_estimate(data: &[u8]) -> Result<EstimateMessage, cdr::CdrError> {
    let mut r = cdr::Reader::new(data)?;
    let mut m = EstimateMessage {
        header: CycleHeader::default(),
        estimate: Estimate::invalid(0.0, uhp_dyn::Flags::empty()),
    };
    for v in m.header.values_mut() {
        get(&mut r, v)?;
    }
    for (f, v) in Estimate::FIELDS.iter().zip(m.estimate.values_mut()) {
        if logged(f) {
            get(&mut r, v)?;
        }
    }
    Ok(m)
}

pub fn encode_diagnostics(buf: &mut Vec<u8>, d: &Diagnostics) {
    let mut w = cdr::Writer::new(buf);
    w.u64(d.t_ns);
    for (_, v) in counter_fields(&d.counters) {
        w.u64(v);
    }
    for v in d.counters.error_classes {
        w.u64(v);
    }
    w.u32(d.cycle_flags_seen);
    w.u32(d.estimate_flags_seen);
    w.u32(d.subscribers);
    w.bool(d.bus_silent);
    w.f64(d.progress);
}

/// A diagnostics record as read back from a log: the counters in
/// [`counter_fields`] order.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DiagnosticsRecord {
    pub t_ns: u64,
    pub counters: [u64; N_COUNTERS],
    pub error_classes: [u64; 9],
    pub cycle_flags_seen: u32,
    pub estimate_flags_seen: u32,
    pub subscribers: u32,
    pub bus_silent: bool,
    pub progress: f64,
}

pub fn decode_diagnostics(data: &[u8]) -> Result<DiagnosticsRecord, cdr::CdrError> {
    let mut r = cdr::Reader::new(data)?;
    let t_ns = r.u64()?;
    let mut counters = [0u64; N_COUNTERS];
    for c in counters.iter_mut() {
        *c = r.u64()?;
    }
    let mut error_classes = [0u64; 9];
    for c in error_classes.iter_mut() {
        *c = r.u64()?;
    }
    Ok(DiagnosticsRecord {
        t_ns,
        counters,
        error_classes,
        cycle_flags_seen: r.u32()?,
        estimate_flags_seen: r.u32()?,
        subscribers: r.u32()?,
        bus_silent: r.bool()?,
        progress: r.f64()?,
    })
}

/// The name of the metadata record every log starts with.
pub const METADATA_NAME: &str = "uhp-daemon";
/// Its key naming the session: the stem of the run's first file (rotated
/// files of one run share it).
pub const SESSION_ID: &str = "session_id";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn diagnostics_round_trip_through_cdr() {
        let mut d = Diagnostics {
            t_ns: 77,
            counters: Counters::default(),
            cycle_flags_seen: 3,
            estimate_flags_seen: 9,
            bus_silent: true,
            subscribers: 2,
            progress: 0.25,
        };
        d.counters.lost_sync = 5;
        d.counters.error_classes[6] = 4;
        let mut b = Vec::new();
        encode_diagnostics(&mut b, &d);
        let r = decode_diagnostics(&b).unwrap();
        let names = counter_fields(&d.counters);
        let at = |n: &str| names.iter().position(|(k, _)| *k == n).unwrap();
        assert_eq!(r.t_ns, 77);
        assert_eq!(r.counters[at("lost_sync")], 5);
        assert_eq!(r.counters[at("bus_off")], 4);
        assert_eq!(r.error_classes[6], 4);
        assert_eq!(
            (r.cycle_flags_seen, r.estimate_flags_seen, r.subscribers),
            (3, 9, 2)
        );
        assert!(r.bus_silent && r.progress == 0.25);
        assert_eq!(
            decode_diagnostics(&b[..b.len() - 3]).unwrap_err(),
            cdr::CdrError::Truncated
        );
    }

    #[test]
    fn frame_and_estimate_round_trip_through_cdr() {
        let f = CanFrame {
            t_ns: 123,
            id: 0x181,
            dlc: 8,
            data: [1, 2, 3, 4, 5, 6, 7, 8],
            ..Default::default()
        };
        let mut b = Vec::new();
        encode_frame(&mut b, &f);
        assert_eq!(b.len(), 4 + 24);
        assert_eq!(decode_frame(&b).unwrap(), f);
        let mut e = Estimate::invalid(0.5, uhp_dyn::Flags::MISSING_INPUT);
        e.x_cn = [1.0, -2.0, 3.5];
        let m = EstimateMessage {
            header: CycleHeader {
                sequence: 9,
                sync_counter: -1,
                ..Default::default()
            },
            estimate: e,
        };
        encode_estimate(&mut b, &m);
        let back = decode_estimate(&b).unwrap();
        assert_eq!(back.header, m.header);
        assert_eq!(back.estimate.x_cn, e.x_cn);
        assert_eq!(back.estimate.flags, e.flags);
        assert!(back.estimate.q[0].is_nan());
        assert!(estimate_msg().contains("float64[3] x_cn\n"));
    }
}
