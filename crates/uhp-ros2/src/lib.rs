//! # uhp-ros2: the uhp records as ROS 2 messages
//!
//! What a ROS 2 node needs to see the daemon's outputs, without ROS 2
//! installed here:
//! - [`types`]: type descriptions and RIHS01 type hashes;
//! - [`msgs`]: `uhp_msgs/msg/Estimate` and `uhp_msgs/msg/Diagnostics`,
//!   generated from the MCAP log's schemas (so from the record's field
//!   tables: a field added to the record is in the ROS 2 type), and the
//!   standard types used (`geometry_msgs/msg/PointStamped`, `WrenchStamped`)
//!   with their CDR encoding;
//! - [`rmw_zenoh`]: the key expressions, liveliness tokens and attachments
//!   with which rmw_zenoh carries a topic over Zenoh;
//! - [`plan`]: what uhp-bridge publishes, from the `[bridge]` table.
//!
//! The CDR of the uhp messages is the MCAP log's
//! ([`uhp_daemon::mcap_schema`]): a ROS 2 subscriber gets the log's bytes.

pub mod msgs;
pub mod plan;
pub mod rmw_zenoh;
pub mod types;
