//! The message types the bridge publishes, and the CDR of the standard ones.

use crate::types::{MsgError, TypeDescription, TypeLibrary};
use uhp_daemon::cdr::Writer;
use uhp_daemon::mcap_schema::{diagnostics_msg, estimate_msg, SCHEMA_DIAGNOSTICS, SCHEMA_ESTIMATE};

pub const POINT_STAMPED: &str = "geometry_msgs/msg/PointStamped";
pub const WRENCH_STAMPED: &str = "geometry_msgs/msg/WrenchStamped";

/// The standard types, as their packages define them (comments left out:
/// they are not part of the hash).
const STANDARD: [(&str, &str); 7] = [
    ("builtin_interfaces/msg/Time", "int32 sec\nuint32 nanosec\n"),
    (
        "std_msgs/msg/Header",
        "builtin_interfaces/Time stamp\nstring frame_id\n",
    ),
    (
        "geometry_msgs/msg/Point",
        "float64 x\nfloat64 y\nfloat64 z\n",
    ),
    (
        "geometry_msgs/msg/Vector3",
        "float64 x\nfloat64 y\nfloat64 z\n",
    ),
    (
        "geometry_msgs/msg/Wrench",
        "geometry_msgs/Vector3 force\ngeometry_msgs/Vector3 torque\n",
    ),
    (
        POINT_STAMPED,
        "std_msgs/Header header\ngeometry_msgs/Point point\n",
    ),
    (
        WRENCH_STAMPED,
        "std_msgs/Header header\ngeometry_msgs/Wrench wrench\n",
    ),
];

/// The `.msg` text of `uhp_msgs/msg/Estimate` and `uhp_msgs/msg/Diagnostics`:
/// the MCAP log's schemas, as shipped in the `uhp_msgs` package.
pub fn uhp_msgs() -> [(&'static str, String); 2] {
    [
        (SCHEMA_ESTIMATE, estimate_msg()),
        (SCHEMA_DIAGNOSTICS, diagnostics_msg()),
    ]
}

/// Every type the bridge publishes and those they refer to.
pub fn library() -> Result<TypeLibrary, MsgError> {
    let mut lib = TypeLibrary::default();
    for (name, text) in STANDARD {
        lib.add(TypeDescription::from_msg(name, text)?);
    }
    for (name, text) in uhp_msgs() {
        lib.add(TypeDescription::from_msg(name, &text)?);
    }
    Ok(lib)
}

/// `std_msgs/Header`: the stamp from nanoseconds since the Unix epoch
/// (seconds saturate at `i32::MAX`, the type's limit, in 2038).
fn header(w: &mut Writer<'_>, stamp_ns: u64, frame_id: &str) {
    w.i32(i32::try_from(stamp_ns / 1_000_000_000).unwrap_or(i32::MAX));
    w.u32((stamp_ns % 1_000_000_000) as u32);
    w.string(frame_id);
}

pub fn encode_point_stamped(buf: &mut Vec<u8>, stamp_ns: u64, frame_id: &str, p: [f64; 3]) {
    let mut w = Writer::new(buf);
    header(&mut w, stamp_ns, frame_id);
    p.iter().for_each(|x| w.f64(*x));
}

pub fn encode_wrench_stamped(
    buf: &mut Vec<u8>,
    stamp_ns: u64,
    frame_id: &str,
    force: [f64; 3],
    torque: [f64; 3],
) {
    let mut w = Writer::new(buf);
    header(&mut w, stamp_ns, frame_id);
    force.iter().chain(&torque).for_each(|x| w.f64(*x));
}

#[cfg(test)]
mod tests {
    use super::*;
    use uhp_daemon::payload::CycleHeader;
    use uhp_dyn::Estimate;

    /// The hashes rosidl generated for these types (in the generated C of
    /// ROS 2 packages, `*__EXPECTED_HASH`).
    #[test]
    fn standard_type_hashes_are_those_rosidl_computes() {
        let lib = library().unwrap();
        for (name, hash) in [
            (
                "builtin_interfaces/msg/Time",
                "b106235e25a4c5ed35098aa0a61a3ee9c9b18d197f398b0e4206cea9acf9c197",
            ),
            (
                "geometry_msgs/msg/Point",
                "6963084842a9b04494d6b2941d11444708d892da2f4b09843b9c43f42a7f6881",
            ),
            (
                "std_msgs/msg/Header",
                "f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01",
            ),
            (
                "geometry_msgs/msg/Wrench",
                "018e8519d57c16adbe97c9fe1460ef21fec7e31bc541de3d653a35895677ce52",
            ),
            (
                WRENCH_STAMPED,
                "8dc3deaf06b2ab281f9f9a742a8961c328ca7cec16e3fd6586d3a5c83fa78f77",
            ),
            (
                POINT_STAMPED,
                "4c0296af86e01e562e9e0405d138a01537247580076c58ea38d7923ac1045897",
            ),
        ] {
            assert_eq!(
                lib.type_hash(name).unwrap(),
                format!("RIHS01_{hash}"),
                "{name}"
            );
        }
    }

    /// The ROS 2 estimate has the record's fields, in order, with their types
    /// and counts (a field added to the record is in it and changes its hash).
    #[test]
    fn the_estimate_type_is_the_record_field_list() {
        let lib = library().unwrap();
        let t = lib.get(SCHEMA_ESTIMATE).unwrap();
        let record: Vec<_> = CycleHeader::FIELDS
            .iter()
            .chain(&Estimate::FIELDS)
            .filter(|f| f.name != "reserved")
            .collect();
        assert_eq!(t.fields.len(), record.len());
        for (f, r) in t.fields.iter().zip(&record) {
            assert_eq!(f.name, r.name);
            assert_eq!(
                f.ty.capacity,
                if r.count == 1 { 0 } else { r.count as u64 },
                "{}",
                r.name
            );
            let base = f.ty.type_id % 48;
            let want = match r.elem {
                uhp_dyn::record::Elem::F64 => 11,
                uhp_dyn::record::Elem::U64 => 9,
                uhp_dyn::record::Elem::U32 => 7,
                uhp_dyn::record::Elem::I32 => 6,
            };
            assert_eq!(base, want, "{}", r.name);
        }
        let h = lib.type_hash(SCHEMA_ESTIMATE).unwrap();
        assert!(h.starts_with("RIHS01_") && h.len() == 7 + 64, "{h}");
    }

    #[test]
    fn the_shipped_msg_files_are_the_generated_ones() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../packaging/ros2/uhp_msgs/msg");
        for (name, text) in uhp_msgs() {
            let file = dir.join(format!("{}.msg", name.rsplit('/').next().unwrap()));
            if std::env::var_os("UHP_WRITE_MSGS").is_some() {
                std::fs::write(&file, &text).unwrap();
            }
            let shipped = std::fs::read_to_string(&file)
                .unwrap_or_else(|e| panic!("{}: {e}", file.display()));
            assert_eq!(
                shipped,
                text,
                "{} is out of date: UHP_WRITE_MSGS=1 cargo test -p uhp-ros2 rewrites it",
                file.display()
            );
        }
    }

    /// `type_hashes.txt` beside the shipped package: each type and its hash.
    #[test]
    fn the_shipped_type_hashes_are_the_computed_ones() {
        let lib = library().unwrap();
        let mut text = String::from("# RIHS01 type hashes of uhp_msgs (as rosidl computes them; uhp-bridge's key expressions use them)\n");
        for (name, _) in uhp_msgs() {
            text += &format!("{name} {}\n", lib.type_hash(name).unwrap());
        }
        let file = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../packaging/ros2/uhp_msgs/type_hashes.txt");
        if std::env::var_os("UHP_WRITE_MSGS").is_some() {
            std::fs::write(&file, &text).unwrap();
        }
        let shipped =
            std::fs::read_to_string(&file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        assert_eq!(
            shipped,
            text,
            "{} is out of date: UHP_WRITE_MSGS=1 cargo test -p uhp-ros2 rewrites it",
            file.display()
        );
    }

    #[test]
    fn geometry_cdr_has_the_header_then_the_values() {
        let mut b = Vec::new();
        encode_point_stamped(
            &mut b,
            1_700_000_000_123_456_789,
            "uhp_base",
            [1.0, 2.0, 3.0],
        );
        // Encapsulation header (4), then the payload, aligned from its own
        // start: sec(4) + nanosec(4) + len(4) + "uhp_base\0"(9) = 21,
        // padded to 24 for the doubles, 3 x 8.
        assert_eq!(&b[4..8], &1_700_000_000i32.to_le_bytes());
        assert_eq!(&b[8..12], &123_456_789u32.to_le_bytes());
        assert_eq!(&b[12..16], &9u32.to_le_bytes());
        assert_eq!(&b[16..25], b"uhp_base\0");
        assert_eq!(&b[25..28], &[0, 0, 0]);
        assert_eq!(b.len(), 4 + 24 + 24);
        assert_eq!(&b[28..36], &1.0f64.to_le_bytes());
        assert_eq!(&b[44..52], &3.0f64.to_le_bytes());
        let mut w = Vec::new();
        encode_wrench_stamped(&mut w, 5, "f", [1.0, 2.0, 3.0], [0.0; 3]);
        // 12 + "f\0"(2) = 14, padded to 16, 6 x 8.
        assert_eq!(w.len(), 4 + 16 + 48);
        assert_eq!(&w[20..28], &1.0f64.to_le_bytes());
    }
}
