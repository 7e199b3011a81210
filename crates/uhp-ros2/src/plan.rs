//! What uhp-bridge publishes, from its `[bridge]` table: each output's key
//! expression, what it carries, its stride and delivery, and for the ROS 2
//! topics the liveliness tokens and publisher GIDs. The bridge only opens
//! the Zenoh publishers and tokens this names.

use crate::msgs::{self, POINT_STAMPED, WRENCH_STAMPED};
use crate::rmw_zenoh::{gid, Node, Qos, Topic};
use crate::types::MsgError;
use uhp_daemon::bridge_config::{BridgeConfig, ClassConfig, Reliability};
use uhp_daemon::mcap_schema::{
    SCHEMA_DIAGNOSTICS, SCHEMA_ESTIMATE, TOPIC_DIAGNOSTICS, TOPIC_ESTIMATE,
};
use uhp_daemon::stream::{Decimation, RateError};

/// The ROS 2 topic names, relative to the node's namespace: the MCAP log's
/// topics for the uhp messages.
pub const ROS2_F_CN: &str = "uhp/f_cn";
pub const ROS2_X_CN: &str = "uhp/x_cn";

/// What an output carries.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Content {
    /// The MCAP log's estimate record (its CDR bytes).
    Estimate,
    /// The MCAP log's diagnostics record, as the daemon encoded it.
    Diagnostics,
    /// `geometry_msgs/msg/WrenchStamped`: F_Cn, no torque.
    Wrench,
    /// `geometry_msgs/msg/PointStamped`: x_Cn.
    Point,
}

/// A ROS 2 publisher's announcement.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Ros2Publisher {
    /// Its liveliness token.
    pub token: String,
    /// The GID in each sample's attachment.
    pub gid: [u8; 16],
}

#[derive(Clone, Debug, PartialEq)]
pub struct Output {
    pub content: Content,
    /// The key expression the samples are put on.
    pub key: String,
    /// `pkg/msg/Name` of the payload.
    pub type_name: String,
    /// Estimates: every `every`-th cycle by sequence number. Diagnostics:
    /// every record (one a second).
    pub every: u64,
    /// Reliable: block the bridge on a slow link rather than drop (always
    /// for the diagnostics).
    pub reliable: bool,
    /// Present for the ROS 2 topics.
    pub ros2: Option<Ros2Publisher>,
}

/// A schema served on a key: the `.msg` text of a plain key's payload.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SchemaKey {
    pub key: String,
    pub type_name: String,
    pub text: String,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    pub outputs: Vec<Output>,
    pub schemas: Vec<SchemaKey>,
    /// The ROS 2 node's liveliness token (when a ROS 2 topic is published).
    pub node_token: Option<String>,
}

#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    #[error("{0}")]
    Rate(#[from] RateError),
    #[error("message types: {0}")]
    Types(#[from] MsgError),
    #[error("robot_id `{0}` cannot be a Zenoh key chunk")]
    RobotId(String),
}

/// The plain keys: `uhp/<robot_id>/estimate` and `/diagnostics`; their
/// schemas on `uhp/<robot_id>/schema/estimate` and `/diagnostics`.
pub fn plain_key(robot_id: &str, what: &str) -> String {
    format!("uhp/{robot_id}/{what}")
}

pub fn schema_key(robot_id: &str, what: &str) -> String {
    format!("uhp/{robot_id}/schema/{what}")
}

/// The outputs of `cfg` for robot `robot_id` at the daemon's `cycle_hz`;
/// `zid` is the Zenoh session's id (in the liveliness tokens).
pub fn plan(
    cfg: &BridgeConfig,
    robot_id: &str,
    cycle_hz: f64,
    zid: &str,
) -> Result<Plan, PlanError> {
    if robot_id.is_empty() || robot_id.contains(['/', '*', '$', '?', '#', '@']) {
        return Err(PlanError::RobotId(robot_id.into()));
    }
    let every = |c: &ClassConfig| Decimation::new(cycle_hz, c.rate_hz).map(|d| d.every);
    let reliable = |c: &ClassConfig| c.reliability == Reliability::Reliable;
    let mut outputs = Vec::new();
    let mut schemas = Vec::new();
    if cfg.plain.enabled {
        let e = every(&cfg.plain)?;
        for (content, what, type_name, text) in [
            (
                Content::Estimate,
                "estimate",
                SCHEMA_ESTIMATE,
                uhp_daemon::mcap_schema::estimate_msg(),
            ),
            (
                Content::Diagnostics,
                "diagnostics",
                SCHEMA_DIAGNOSTICS,
                uhp_daemon::mcap_schema::diagnostics_msg(),
            ),
        ] {
            outputs.push(Output {
                content,
                key: plain_key(robot_id, what),
                type_name: type_name.into(),
                every: if content == Content::Diagnostics {
                    1
                } else {
                    e
                },
                reliable: content == Content::Diagnostics || reliable(&cfg.plain),
                ros2: None,
            });
            schemas.push(SchemaKey {
                key: schema_key(robot_id, what),
                type_name: type_name.into(),
                text,
            });
        }
    }
    let r = &cfg.ros2;
    let node = Node {
        domain_id: r.domain_id,
        zid: zid.into(),
        id: 0,
        namespace: r.namespace.clone(),
        name: r.node_name.clone(),
    };
    let lib = msgs::library()?;
    let mut entity = 0u32;
    let mut ros2 = |class: &ClassConfig,
                    content: Content,
                    name: &str,
                    type_name: &str|
     -> Result<Output, PlanError> {
        entity += 1;
        let topic = Topic {
            domain_id: r.domain_id,
            name: node.topic_name(name),
            type_name: type_name.into(),
            type_hash: lib.type_hash(type_name)?,
        };
        // The diagnostics (one record a second) always reliably.
        let qos = Qos {
            reliable: content == Content::Diagnostics || reliable(class),
            depth: class.depth,
        };
        let token = node.publisher_token(entity, &topic, qos);
        Ok(Output {
            content,
            key: topic.data_key(),
            type_name: type_name.into(),
            every: if content == Content::Diagnostics {
                1
            } else {
                every(class)?
            },
            reliable: qos.reliable,
            ros2: Some(Ros2Publisher {
                gid: gid(&token),
                token,
            }),
        })
    };
    let relative = |t: &str| t.trim_start_matches('/').to_string();
    if r.estimate.enabled {
        outputs.push(ros2(
            &r.estimate,
            Content::Estimate,
            &relative(TOPIC_ESTIMATE),
            SCHEMA_ESTIMATE,
        )?);
        outputs.push(ros2(
            &r.estimate,
            Content::Diagnostics,
            &relative(TOPIC_DIAGNOSTICS),
            SCHEMA_DIAGNOSTICS,
        )?);
    }
    if r.geometry.enabled {
        outputs.push(ros2(
            &r.geometry,
            Content::Wrench,
            ROS2_F_CN,
            WRENCH_STAMPED,
        )?);
        outputs.push(ros2(&r.geometry, Content::Point, ROS2_X_CN, POINT_STAMPED)?);
    }
    let node_token = outputs
        .iter()
        .any(|o| o.ros2.is_some())
        .then(|| node.token());
    Ok(Plan {
        outputs,
        schemas,
        node_token,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_publishes_plain_keys_and_four_ros2_topics() {
        let cfg = BridgeConfig::default();
        let p = plan(&cfg, "uhp-7", 1000.0, "f00d").unwrap();
        let keys: Vec<&str> = p.outputs.iter().map(|o| o.key.as_str()).collect();
        let lib = msgs::library().unwrap();
        let h = |t: &str| lib.type_hash(t).unwrap();
        assert_eq!(
            keys,
            [
                "uhp/uhp-7/estimate".to_string(),
                "uhp/uhp-7/diagnostics".to_string(),
                format!(
                    "0/uhp/estimate/uhp_msgs::msg::dds_::Estimate_/{}",
                    h(SCHEMA_ESTIMATE)
                ),
                format!(
                    "0/uhp/diagnostics/uhp_msgs::msg::dds_::Diagnostics_/{}",
                    h(SCHEMA_DIAGNOSTICS)
                ),
                format!(
                    "0/uhp/f_cn/geometry_msgs::msg::dds_::WrenchStamped_/{}",
                    h(WRENCH_STAMPED)
                ),
                format!(
                    "0/uhp/x_cn/geometry_msgs::msg::dds_::PointStamped_/{}",
                    h(POINT_STAMPED)
                ),
            ]
        );
        // 1 kHz for the records, 100 Hz for the geometry; diagnostics as they come.
        let every: Vec<u64> = p.outputs.iter().map(|o| o.every).collect();
        assert_eq!(every, [1, 1, 1, 1, 10, 10]);
        assert_eq!(
            p.node_token.as_deref(),
            Some("@ros2_lv/0/f00d/0/0/NN/%/%/uhp_bridge")
        );
        let tokens: Vec<&str> = p
            .outputs
            .iter()
            .filter_map(|o| o.ros2.as_ref())
            .map(|r| r.token.as_str())
            .collect();
        assert_eq!(tokens.len(), 4);
        assert!(tokens[2].starts_with("@ros2_lv/0/f00d/0/3/MP/%/%/uhp_bridge/%uhp%f_cn/geometry_msgs::msg::dds_::WrenchStamped_/RIHS01_"));
        // Best effort, depth 10; the diagnostics reliable.
        assert!(
            [0, 2, 3]
                .iter()
                .all(|&i| tokens[i].ends_with("/2::,10:,:,:,,")),
            "{tokens:?}"
        );
        assert!(tokens[1].ends_with("/::,10:,:,:,,"), "{}", tokens[1]);
        let reliable: Vec<bool> = p.outputs.iter().map(|o| o.reliable).collect();
        assert_eq!(reliable, [false, true, false, true, false, false]);
        assert_eq!(p.schemas[0].key, "uhp/uhp-7/schema/estimate");
        assert_eq!(p.schemas[0].text, uhp_daemon::mcap_schema::estimate_msg());
    }

    #[test]
    fn classes_switch_off_and_set_their_rate_and_delivery() {
        let mut cfg = BridgeConfig::default();
        cfg.plain.enabled = false;
        cfg.ros2.geometry.enabled = false;
        cfg.ros2.estimate.rate_hz = 250.0;
        cfg.ros2.estimate.reliability = Reliability::Reliable;
        cfg.ros2.namespace = "/lab/uhp1".into();
        cfg.ros2.domain_id = 7;
        let p = plan(&cfg, "r", 1000.0, "1").unwrap();
        assert_eq!(p.outputs.len(), 2);
        assert!(p.schemas.is_empty());
        assert!(
            p.outputs[0].key.starts_with("7/lab/uhp1/uhp/estimate/"),
            "{}",
            p.outputs[0].key
        );
        assert_eq!((p.outputs[0].every, p.outputs[0].reliable), (4, true));
        let t = &p.outputs[0].ros2.as_ref().unwrap().token;
        assert!(
            t.contains("/%lab%uhp1/uhp_bridge/%lab%uhp1%uhp%estimate/")
                && t.ends_with("/::,10:,:,:,,"),
            "{t}"
        );
        cfg.ros2.estimate.enabled = false;
        let p = plan(&cfg, "r", 1000.0, "1").unwrap();
        assert!(p.outputs.is_empty() && p.node_token.is_none());
    }

    #[test]
    fn bad_input_is_a_typed_error() {
        let cfg = BridgeConfig::default();
        assert!(matches!(
            plan(&cfg, "a/b", 1000.0, "1"),
            Err(PlanError::RobotId(_))
        ));
        assert!(matches!(
            plan(&cfg, "", 1000.0, "1"),
            Err(PlanError::RobotId(_))
        ));
        assert!(matches!(
            plan(&cfg, "r", 10.0, "1"),
            Err(PlanError::Rate(_))
        ));
    }
}
