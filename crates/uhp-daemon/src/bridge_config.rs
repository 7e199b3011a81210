//! The `[bridge]` table: how `uhp-bridge` republishes the daemon's
//! estimates and diagnostics over Zenoh (plain keys and ROS 2 topics laid
//! out as rmw_zenoh lays them out). Read by the bridge, checked by
//! `uhp-daemon check-config` with the rest of the file.

use serde::Deserialize;
use std::net::IpAddr;
use std::path::PathBuf;

/// Zenoh session mode.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ZenohMode {
    /// Connects to routers (or peers) and listens on nothing: the default.
    #[default]
    Client,
    /// A peer: connects and, when `listen` names endpoints, accepts.
    Peer,
}

/// ROS 2 reliability, as `ros2 topic info -v` shows it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Reliability {
    #[default]
    BestEffort,
    Reliable,
}

/// One class of subscribers: its rate and delivery.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClassConfig {
    /// Publish at all.
    pub enabled: bool,
    /// Estimates per second (at most the cycle rate, `1e6 / bus.period_us`):
    /// every n-th cycle by sequence number.
    pub rate_hz: f64,
    /// Best effort drops a sample rather than wait for a slow link;
    /// reliable retransmits (and then blocks the bridge, never the daemon).
    pub reliability: Reliability,
    /// KEEP_LAST depth announced to ROS 2 (1..=10000).
    pub depth: u32,
}

impl Default for ClassConfig {
    fn default() -> Self {
        ClassConfig {
            enabled: true,
            rate_hz: 1000.0,
            reliability: Reliability::BestEffort,
            depth: 10,
        }
    }
}

/// The ROS 2 side.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Ros2Config {
    /// `ROS_DOMAIN_ID` of the ROS 2 graph (0..=232, as ROS 2 allows).
    pub domain_id: u32,
    /// Node namespace ("/" or "/lab/uhp1").
    pub namespace: String,
    pub node_name: String,
    /// `frame_id` of the geometry messages: the robot's base frame.
    pub frame_id: String,
    /// `uhp_msgs/msg/Estimate` on `estimate`, `uhp_msgs/msg/Diagnostics`
    /// on `diagnostics` (the MCAP log's records).
    pub estimate: ClassConfig,
    /// `geometry_msgs/msg/WrenchStamped` (F_Cn) and `PointStamped` (x_Cn).
    pub geometry: ClassConfig,
}

impl Default for Ros2Config {
    fn default() -> Self {
        Ros2Config {
            domain_id: 0,
            namespace: "/".into(),
            node_name: "uhp_bridge".into(),
            frame_id: "uhp_base".into(),
            estimate: ClassConfig::default(),
            geometry: ClassConfig {
                rate_hz: 100.0,
                ..ClassConfig::default()
            },
        }
    }
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BridgeConfig {
    pub mode: ZenohMode,
    /// Zenoh endpoints to connect to (`tcp/HOST:PORT`, `tls/HOST:PORT`):
    /// the lab's router. Default: a router on this host (rmw_zenohd's port).
    pub connect: Vec<String>,
    /// Endpoints to accept connections on; none by default. An address
    /// other than the loopback also needs `listen_beyond_loopback`.
    pub listen: Vec<String>,
    pub listen_beyond_loopback: bool,
    /// A Zenoh configuration file (JSON5) the session starts from: TLS
    /// certificates, access control, ... (docs/daemon.md). `mode`,
    /// `connect` and `listen` above replace its own.
    pub zenoh_config: Option<PathBuf>,
    /// Plain Zenoh keys `uhp/<robot_id>/estimate|diagnostics`.
    pub plain: ClassConfig,
    pub ros2: Ros2Config,
}

impl Default for BridgeConfig {
    fn default() -> Self {
        BridgeConfig {
            mode: ZenohMode::Client,
            connect: vec!["tcp/127.0.0.1:7447".into()],
            listen: Vec::new(),
            listen_beyond_loopback: false,
            zenoh_config: None,
            plain: ClassConfig::default(),
            ros2: Ros2Config::default(),
        }
    }
}

/// The highest ROS_DOMAIN_ID ROS 2 accepts.
pub const MAX_DOMAIN_ID: u32 = 232;
pub const MAX_DEPTH: u32 = 10_000;

/// The address of a `proto/HOST:PORT` endpoint (Zenoh's locator syntax,
/// without its `?metadata` / `#config` suffixes).
fn endpoint_addr(e: &str) -> Result<(&str, &str), String> {
    let e = e.split(['?', '#']).next().unwrap_or(e);
    let (proto, addr) = e.split_once('/').ok_or_else(|| {
        format!("`{e}`: an endpoint is PROTOCOL/HOST:PORT, e.g. tcp/127.0.0.1:7447")
    })?;
    if !["tcp", "tls", "udp", "quic"].contains(&proto) {
        return Err(format!(
            "`{e}`: protocol `{proto}` is not tcp, tls, udp or quic"
        ));
    }
    let (host, port) = addr
        .rsplit_once(':')
        .ok_or_else(|| format!("`{e}`: no :PORT"))?;
    port.parse::<u16>()
        .map_err(|_| format!("`{e}`: port `{port}` is not a number in 0..=65535"))?;
    Ok((proto, host.trim_start_matches('[').trim_end_matches(']')))
}

fn is_loopback(host: &str) -> bool {
    host == "localhost" || host.parse::<IpAddr>().is_ok_and(|a| a.is_loopback())
}

/// A ROS 2 name part: letters, digits, `_`, not starting with a digit.
fn ros_token_problem(t: &str) -> Option<String> {
    let ok = !t.is_empty()
        && !t.starts_with(|c: char| c.is_ascii_digit())
        && t.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
        && !t.contains("__");
    (!ok).then(|| {
        format!(
            "`{t}` is not a ROS 2 name (letters, digits, single `_`, not starting with a digit)"
        )
    })
}

impl ClassConfig {
    fn validate(&self, key: &str, cycle_hz: f64) -> Result<(), (String, String)> {
        crate::stream::Decimation::new(cycle_hz, self.rate_hz)
            .map_err(|e| (format!("{key}.rate_hz"), e.to_string()))?;
        if !(1..=MAX_DEPTH).contains(&self.depth) {
            return Err((
                format!("{key}.depth"),
                format!("must be in 1..={MAX_DEPTH}, got {}", self.depth),
            ));
        }
        Ok(())
    }
}

impl BridgeConfig {
    /// Range checks; `cycle_hz` is the daemon's cycle rate.
    pub fn validate(&self, cycle_hz: f64) -> Result<(), (String, String)> {
        for e in &self.connect {
            endpoint_addr(e).map_err(|m| ("bridge.connect".to_string(), m))?;
        }
        for e in &self.listen {
            let (_, host) = endpoint_addr(e).map_err(|m| ("bridge.listen".to_string(), m))?;
            if !is_loopback(host) && !self.listen_beyond_loopback {
                return Err((
                    "bridge.listen".into(),
                    format!("`{e}` accepts connections from other hosts: set listen_beyond_loopback = true to mean it"),
                ));
            }
        }
        if self.mode == ZenohMode::Client && !self.listen.is_empty() {
            return Err((
                "bridge.listen".into(),
                "a Zenoh client listens on nothing: set mode = \"peer\"".into(),
            ));
        }
        if self.mode == ZenohMode::Client && self.connect.is_empty() && self.zenoh_config.is_none()
        {
            return Err((
                "bridge.connect".into(),
                "a Zenoh client needs a router to connect to".into(),
            ));
        }
        if let Some(p) = &self.zenoh_config {
            if !p.is_absolute() {
                return Err((
                    "bridge.zenoh_config".into(),
                    "must be an absolute path".into(),
                ));
            }
        }
        self.plain.validate("bridge.plain", cycle_hz)?;
        let r = &self.ros2;
        if r.domain_id > MAX_DOMAIN_ID {
            return Err((
                "bridge.ros2.domain_id".into(),
                format!("must be in 0..={MAX_DOMAIN_ID}, got {}", r.domain_id),
            ));
        }
        if !r.namespace.starts_with('/') || (r.namespace.len() > 1 && r.namespace.ends_with('/')) {
            return Err((
                "bridge.ros2.namespace".into(),
                "must start with `/` and not end with one (\"/\" or \"/lab/uhp1\")".into(),
            ));
        }
        for t in r.namespace.split('/').filter(|t| !t.is_empty()) {
            if let Some(m) = ros_token_problem(t) {
                return Err(("bridge.ros2.namespace".into(), m));
            }
        }
        if let Some(m) = ros_token_problem(&r.node_name) {
            return Err(("bridge.ros2.node_name".into(), m));
        }
        if r.frame_id.is_empty() || r.frame_id.chars().any(|c| c.is_control()) {
            return Err((
                "bridge.ros2.frame_id".into(),
                "must be a non-empty printable name".into(),
            ));
        }
        r.estimate.validate("bridge.ros2.estimate", cycle_hz)?;
        r.geometry.validate("bridge.ros2.geometry", cycle_hz)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check(toml_text: &str) -> Result<(), (String, String)> {
        #[derive(Deserialize)]
        struct F {
            bridge: BridgeConfig,
        }
        let f: F = toml::from_str(toml_text).map_err(|e| ("parse".to_string(), e.to_string()))?;
        f.bridge.validate(1000.0)
    }

    #[test]
    fn the_default_connects_to_a_local_router_and_listens_on_nothing() {
        let b = BridgeConfig::default();
        assert_eq!(b.mode, ZenohMode::Client);
        assert!(b.listen.is_empty());
        assert_eq!(b.connect, ["tcp/127.0.0.1:7447"]);
        b.validate(1000.0).unwrap();
    }

    #[test]
    fn listening_beyond_the_loopback_must_be_asked_for() {
        let base = "[bridge]\nmode = \"peer\"\n";
        check(&format!(
            "{base}listen = [\"tcp/127.0.0.1:7447\", \"tcp/[::1]:7448\"]"
        ))
        .unwrap();
        let e = check(&format!("{base}listen = [\"tcp/0.0.0.0:7447\"]")).unwrap_err();
        assert_eq!(e.0, "bridge.listen");
        assert!(e.1.contains("listen_beyond_loopback"), "{}", e.1);
        check(&format!(
            "{base}listen = [\"tcp/0.0.0.0:7447\"]\nlisten_beyond_loopback = true"
        ))
        .unwrap();
        let e = check("[bridge]\nlisten = [\"tcp/127.0.0.1:7447\"]").unwrap_err();
        assert!(e.1.contains("peer"), "{}", e.1);
    }

    #[test]
    fn bad_values_name_their_key() {
        for (t, key) in [
            ("[bridge]\nconnect = [\"127.0.0.1:7447\"]", "bridge.connect"),
            (
                "[bridge]\nconnect = [\"tcp/127.0.0.1:99999\"]",
                "bridge.connect",
            ),
            ("[bridge]\nconnect = [\"http/h:1\"]", "bridge.connect"),
            ("[bridge.plain]\nrate_hz = 0", "bridge.plain.rate_hz"),
            ("[bridge.plain]\nrate_hz = 2000", "bridge.plain.rate_hz"),
            ("[bridge.ros2]\ndomain_id = 233", "bridge.ros2.domain_id"),
            (
                "[bridge.ros2]\nnamespace = \"lab\"",
                "bridge.ros2.namespace",
            ),
            (
                "[bridge.ros2]\nnamespace = \"/lab/2uhp\"",
                "bridge.ros2.namespace",
            ),
            (
                "[bridge.ros2]\nnode_name = \"uhp-bridge\"",
                "bridge.ros2.node_name",
            ),
            (
                "[bridge.ros2.geometry]\ndepth = 0",
                "bridge.ros2.geometry.depth",
            ),
            (
                "[bridge]\nzenoh_config = \"zenoh.json5\"",
                "bridge.zenoh_config",
            ),
        ] {
            let t = if t.starts_with("[bridge]") {
                t.to_string()
            } else {
                format!("[bridge]\n{t}")
            };
            assert_eq!(check(&t).unwrap_err().0, key, "{t}");
        }
        assert!(check("[bridge]\nport = 1")
            .unwrap_err()
            .1
            .contains("unknown field"));
    }
}
