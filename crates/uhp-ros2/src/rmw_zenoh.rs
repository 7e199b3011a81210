//! How rmw_zenoh (the ROS 2 middleware on Zenoh) lays a topic out:
//! - data on `<domain_id>/<topic without its leading slash>/<DDS type name>/<RIHS01 hash>`;
//! - a liveliness token per node (`NN`) and per publisher (`MP`):
//!   `@ros2_lv/<domain_id>/<zid>/<node id>/<entity id>/<kind>/<enclave>/<namespace>/<node>[/<topic>/<type>/<hash>/<qos>]`,
//!   `/` inside a name written `%`;
//! - each sample's attachment: sequence number (i64), source timestamp (i64,
//!   ns) and the publisher's 16-byte GID, in Zenoh's serialization
//!   (little-endian integers; the GID a sequence: its length as a LEB128
//!   varint, then the bytes).
//!
//! The QoS part is rmw_zenoh's: each setting left empty when it is
//! rmw_zenoh's default (reliable, volatile, keep last 42, infinite
//! deadline, lifespan and lease), as
//! `reliability:durability:history,depth:deadline_s,deadline_ns:lifespan_s,lifespan_ns:liveliness,lease_s,lease_ns`.

use crate::types::dds_type_name;
use sha2::{Digest, Sha256};

pub const ADMIN_SPACE: &str = "@ros2_lv";
/// rmw_zenoh's default depth.
pub const DEFAULT_DEPTH: u32 = 42;
/// `rmw_qos_reliability_policy_e`.
const RELIABILITY_BEST_EFFORT: u32 = 2;

/// A `/`-separated ROS 2 name as one key chunk.
pub fn mangle(name: &str) -> String {
    name.replace('/', "%")
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Qos {
    pub reliable: bool,
    /// KEEP_LAST depth.
    pub depth: u32,
}

impl Qos {
    /// The QoS chunk of a liveliness token.
    pub fn key(&self) -> String {
        let rel = if self.reliable {
            String::new()
        } else {
            RELIABILITY_BEST_EFFORT.to_string()
        };
        let depth = if self.depth == DEFAULT_DEPTH {
            String::new()
        } else {
            self.depth.to_string()
        };
        format!("{rel}::,{depth}:,:,:,,")
    }
}

/// A topic: its name, type and type hash.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Topic {
    pub domain_id: u32,
    /// Fully qualified: `/ns/name`.
    pub name: String,
    /// `pkg/msg/Name`.
    pub type_name: String,
    /// `RIHS01_...`.
    pub type_hash: String,
}

impl Topic {
    /// The key its samples are put on.
    pub fn data_key(&self) -> String {
        format!(
            "{}/{}/{}/{}",
            self.domain_id,
            self.name.trim_matches('/'),
            dds_type_name(&self.type_name),
            self.type_hash
        )
    }
}

/// The node all of the bridge's publishers belong to.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Node {
    pub domain_id: u32,
    /// The Zenoh session's id, as Zenoh prints it.
    pub zid: String,
    /// The node's id in the session.
    pub id: u32,
    /// `/` or `/a/b`.
    pub namespace: String,
    pub name: String,
}

impl Node {
    fn prefix(&self, entity: u32, kind: &str) -> String {
        format!(
            "{ADMIN_SPACE}/{}/{}/{}/{entity}/{kind}/%/{}/{}",
            self.domain_id,
            self.zid,
            self.id,
            mangle(&self.namespace),
            mangle(&self.name)
        )
    }

    pub fn token(&self) -> String {
        self.prefix(self.id, "NN")
    }

    /// The fully qualified name of a topic relative to the node's namespace.
    pub fn topic_name(&self, relative: &str) -> String {
        if self.namespace == "/" {
            format!("/{relative}")
        } else {
            format!("{}/{relative}", self.namespace)
        }
    }

    /// The token of publisher `entity` (unique in the session) on `topic`.
    pub fn publisher_token(&self, entity: u32, topic: &Topic, qos: Qos) -> String {
        format!(
            "{}/{}/{}/{}/{}",
            self.prefix(entity, "MP"),
            mangle(&topic.name),
            dds_type_name(&topic.type_name),
            topic.type_hash,
            qos.key()
        )
    }
}

/// A publisher's GID: 16 bytes derived from its token (unique as the token is).
pub fn gid(token: &str) -> [u8; 16] {
    let d = Sha256::digest(token.as_bytes());
    d[..16].try_into().expect("a SHA-256 digest has 32 bytes")
}

/// A sample's attachment (33 bytes).
pub fn attachment(sequence: i64, source_timestamp_ns: i64, gid: &[u8; 16]) -> [u8; 33] {
    let mut a = [0u8; 33];
    a[..8].copy_from_slice(&sequence.to_le_bytes());
    a[8..16].copy_from_slice(&source_timestamp_ns.to_le_bytes());
    a[16] = 16;
    a[17..].copy_from_slice(gid);
    a
}

#[cfg(test)]
mod tests {
    use super::*;

    fn node() -> Node {
        Node {
            domain_id: 3,
            zid: "a1b2".into(),
            id: 0,
            namespace: "/".into(),
            name: "uhp_bridge".into(),
        }
    }

    #[test]
    fn keys_and_tokens_are_laid_out_as_rmw_zenoh_does() {
        let n = node();
        let t = Topic {
            domain_id: 3,
            name: n.topic_name("uhp/estimate"),
            type_name: "uhp_msgs/msg/Estimate".into(),
            type_hash: "RIHS01_00".into(),
        };
        assert_eq!(
            t.data_key(),
            "3/uhp/estimate/uhp_msgs::msg::dds_::Estimate_/RIHS01_00"
        );
        assert_eq!(n.token(), "@ros2_lv/3/a1b2/0/0/NN/%/%/uhp_bridge");
        assert_eq!(
            n.publisher_token(2, &t, Qos { reliable: false, depth: 10 }),
            "@ros2_lv/3/a1b2/0/2/MP/%/%/uhp_bridge/%uhp%estimate/uhp_msgs::msg::dds_::Estimate_/RIHS01_00/2::,10:,:,:,,"
        );
        assert_eq!(
            Qos {
                reliable: true,
                depth: DEFAULT_DEPTH
            }
            .key(),
            "::,:,:,:,,"
        );
        let ns = Node {
            namespace: "/lab/uhp1".into(),
            ..node()
        };
        assert_eq!(ns.topic_name("uhp/x_cn"), "/lab/uhp1/uhp/x_cn");
        assert_eq!(ns.token(), "@ros2_lv/3/a1b2/0/0/NN/%/%lab%uhp1/uhp_bridge");
    }

    #[test]
    fn the_attachment_is_sequence_timestamp_and_gid() {
        let g = gid("x");
        let a = attachment(7, -1, &g);
        assert_eq!(&a[..8], &7i64.to_le_bytes());
        assert_eq!(&a[8..16], &(-1i64).to_le_bytes());
        assert_eq!(a[16], 16);
        assert_eq!(&a[17..], &g);
        assert_ne!(gid("x"), gid("y"));
    }
}
