//! The daemon's one TOML configuration file.
//!
//! Unknown keys and bad values are errors that name the file, the line and
//! the key: syntax and type errors come from toml's own spans, range checks
//! done after parsing are located with the document's spans.

use serde::Deserialize;
use std::path::{Path, PathBuf};
use uhp_dyn::estimator::EstimatorConfig;
use uhp_kin::Params;
use uhp_sim::sim::SimConfig;

/// A configuration problem, located in the file when possible.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigError {
    pub file: String,
    /// 1-based line, when the key is in the file.
    pub line: Option<usize>,
    /// Dotted key, e.g. `mapping.pot_mm_per_mv`.
    pub key: String,
    pub message: String,
}

impl std::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.file)?;
        if let Some(l) = self.line {
            write!(f, ":{l}")?;
        }
        // No key (the file itself cannot be read): no empty `` in the message.
        if !self.key.is_empty() {
            write!(f, ": `{}`", self.key)?;
        }
        write!(f, ": {}", self.message)
    }
}
impl std::error::Error for ConfigError {}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SourceKind {
    /// The built-in simulated robot (uhp_dyn::sim).
    #[default]
    Sim,
    /// A SocketCAN interface, listen-only.
    Socketcan,
    /// A `candump -L` log file.
    Candump,
    /// An MCAP log written by this daemon (file or directory).
    Mcap,
}

/// How fast a sim or replay source delivers frames.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Pacing {
    /// At the recorded (or simulated) rate, on the wall clock.
    #[default]
    Realtime,
    /// As fast as possible; outputs block instead of dropping.
    Fast,
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SourceConfig {
    pub kind: SourceKind,
    /// SocketCAN interface (kind = "socketcan").
    pub interface: String,
    /// Log file or directory (kind = "candump" / "mcap").
    pub path: Option<PathBuf>,
    pub pacing: Pacing,
    /// Bus bit rate (bit/s): the simulated robot spaces its frames by it.
    pub bitrate: u32,
    /// Socket receive buffer (bytes) for SocketCAN; 0 keeps the kernel default.
    pub rx_buffer_bytes: u32,
}

impl Default for SourceConfig {
    fn default() -> Self {
        Self {
            kind: SourceKind::Sim,
            interface: "can0".into(),
            path: None,
            pacing: Pacing::Realtime,
            bitrate: 1_000_000,
            rx_buffer_bytes: 0,
        }
    }
}

/// Cycle assembly.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BusConfig {
    /// DBC file, relative to the configuration file.
    pub dbc: PathBuf,
    /// Cycles start at SYNC; false closes cycles on a fixed period instead.
    pub sync: bool,
    /// The SYNC message (`MESSAGE.signal` of its counter).
    pub sync_counter: String,
    /// The SYNC counter runs 1..=this (CANopen overflow value).
    pub sync_counter_max: u32,
    /// Nominal cycle period (us).
    pub period_us: u32,
    /// A cycle closes this long after its SYNC if the next SYNC has not come (us).
    pub cycle_timeout_us: u32,
    /// Close as soon as every mapped message has arrived (lowest latency).
    pub close_when_complete: bool,
    /// A message missing from a cycle holds its last value (flagged stale) for
    /// at most this many cycles; after that its channels are missing.
    pub max_hold_cycles: u32,
    /// No frame for this long (ms) counts a silent-bus event.
    pub silent_after_ms: u32,
    /// Where the sample time `t` comes from.
    pub time_base: TimeBase,
}

/// The estimator's clock.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum TimeBase {
    /// Whole SYNC periods (lost SYNCs counted), slowly disciplined to the
    /// receive clock: arrival jitter does not reach rates and forces.
    #[default]
    Nominal,
    /// The SYNC frame's receive timestamp, jitter included.
    Receive,
}

impl Default for BusConfig {
    fn default() -> Self {
        Self {
            dbc: "uhp.dbc".into(),
            sync: true,
            sync_counter: "SYNC.counter".into(),
            sync_counter_max: 240,
            period_us: 1000,
            cycle_timeout_us: 950,
            close_when_complete: true,
            max_hold_cycles: 2,
            silent_after_ms: 100,
            time_base: TimeBase::Nominal,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum TorqueSource {
    /// Current actual value x torque per mA.
    #[default]
    Current,
    /// Torque actual value (per mille of the rated torque).
    TorqueActual,
}

/// DBC signals to estimator inputs, with unit conversions. The simulated
/// robot encodes its samples with the same mapping.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MappingConfig {
    /// Drum encoder position of motor 1, 2 (`MESSAGE.signal`, increments).
    pub position: [String; 2],
    /// Motor current of motor 1, 2 (mA).
    pub current: [String; 2],
    /// Torque actual value of motor 1, 2 (per mille of rated torque).
    pub torque_actual: [String; 2],
    /// Drive statuswords (bit 3 = fault).
    pub statusword: [String; 2],
    /// Potentiometers of S_A, S_B (mV).
    pub potentiometer: [String; 2],
    /// Inclinometer roll, pitch; empty to disable.
    pub inclinometer: Vec<String>,
    /// Force sensor x, y, z; empty to disable (validation only).
    pub force: Vec<String>,
    pub torque_source: TorqueSource,
    /// Encoder increments per drum revolution.
    pub encoder_increments_per_rev: f64,
    /// Encoder reading at q_m = 0 (increments).
    pub encoder_zero: [f64; 2],
    /// Drum torque per mA of motor current (N m / mA).
    pub torque_per_ma: f64,
    /// Rated torque at the drum for the torque actual value (N m).
    pub rated_torque_nm: f64,
    /// Potentiometer gain (mm per mV).
    pub pot_mm_per_mv: f64,
    /// Potentiometer reading at zero elongation (mm).
    pub pot_offset_mm: [f64; 2],
    /// Inclinometer DBC unit to rad (the DBC gives degrees at 0.01 deg per bit).
    pub inclinometer_rad_per_unit: f64,
    /// Force DBC unit to N.
    pub force_n_per_unit: f64,
}

impl Default for MappingConfig {
    fn default() -> Self {
        let pair = |a: &str, b: &str| [a.to_string(), b.to_string()];
        Self {
            position: pair(
                "DRIVE1_TPDO1.position_actual",
                "DRIVE2_TPDO1.position_actual",
            ),
            current: pair(
                "DRIVE1_TPDO1.current_actual_avg",
                "DRIVE2_TPDO1.current_actual_avg",
            ),
            torque_actual: pair("DRIVE1_TPDO2.torque_actual", "DRIVE2_TPDO2.torque_actual"),
            statusword: pair("DRIVE1_TPDO2.statusword", "DRIVE2_TPDO2.statusword"),
            potentiometer: pair("DRIVE1_TPDO2.analog_input_1", "DRIVE2_TPDO2.analog_input_1"),
            inclinometer: vec![
                "INCLINOMETER_TPDO1.roll".into(),
                "INCLINOMETER_TPDO1.pitch".into(),
            ],
            force: vec![
                "FORCE_TPDO1.force_x".into(),
                "FORCE_TPDO1.force_y".into(),
                "FORCE_TPDO1.force_z".into(),
            ],
            torque_source: TorqueSource::Current,
            encoder_increments_per_rev: 16384.0,
            encoder_zero: [0.0; 2],
            torque_per_ma: 0.001,
            rated_torque_nm: 10.0,
            pot_mm_per_mv: 0.001,
            pot_offset_mm: [0.0; 2],
            inclinometer_rad_per_unit: std::f64::consts::PI / 180.0,
            force_n_per_unit: 1.0,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Compression {
    #[default]
    Zstd,
    None,
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OutputsConfig {
    /// iceoryx2 publish-subscribe service (and event service) name.
    pub service: String,
    /// A private iceoryx2 root (a directory only the daemon's user may
    /// write, e.g. under systemd's RuntimeDirectory); absent: iceoryx2's
    /// shared default in /tmp (see `ipc_root`).
    pub iceoryx2_root: Option<PathBuf>,
    /// Samples a subscriber can queue before the oldest is overwritten.
    pub subscriber_buffer: usize,
    pub max_subscribers: usize,
    /// Notify the event service after each publish (wakes waiting
    /// subscribers; a subscriber that polls on its own period needs none,
    /// and the wake-up is most of the per-cycle cost).
    pub notify: bool,
    /// Write MCAP logs.
    pub mcap: bool,
    /// MCAP directory, relative to the working directory.
    pub mcap_dir: PathBuf,
    pub mcap_prefix: String,
    pub compression: Compression,
    /// Uncompressed chunk size (bytes).
    pub chunk_bytes: u64,
    /// Start a new file after this many MiB ...
    pub rotate_mib: u64,
    /// ... or this many seconds.
    pub rotate_s: u64,
    /// Close the current chunk and flush to the OS this often (ms).
    pub flush_ms: u64,
    /// Also fsync on each flush (survives power loss, costs disk writes).
    pub fsync: bool,
    /// Records queued for the writer thread before new ones are dropped:
    /// the longest writer stall that loses nothing, at ~8,000 records/s of a
    /// 1 kHz bus (default [`LOG_QUEUE_STALL_S`] s; each slot holds a record
    /// once cycled, so this sets most of the daemon's RSS).
    pub log_queue: usize,
    /// Status line on stderr every this many ms; 0 disables it.
    pub status_ms: u64,
}

impl Default for OutputsConfig {
    fn default() -> Self {
        Self {
            service: "uhp/estimate".into(),
            iceoryx2_root: None,
            subscriber_buffer: 1024,
            max_subscribers: 8,
            notify: true,
            mcap: true,
            mcap_dir: "logs".into(),
            mcap_prefix: "uhp".into(),
            compression: Compression::Zstd,
            chunk_bytes: 4 << 20,
            rotate_mib: 1024,
            rotate_s: 3600,
            flush_ms: 1000,
            fsync: false,
            log_queue: LOG_QUEUE_STALL_S * 8192,
            status_ms: 1000,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct SystemConfig {
    /// SCHED_FIFO priority of the estimation thread (1..=99); 0 keeps SCHED_OTHER.
    pub realtime_priority: i32,
    /// mlockall(MCL_CURRENT | MCL_FUTURE) at start.
    pub lock_memory: bool,
    /// CPUs the estimation thread may run on (e.g. `[1]`, a core kept free
    /// of other load); empty = any.
    pub cpus: Vec<usize>,
}

/// The whole file.
#[derive(Clone, Debug, PartialEq, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Robot model parameters (uhp_kin::Params, Table 1 by default).
    pub params: Params,
    /// A parameter file (e.g. written by `uhp-ident`), relative to
    /// this file: its `[params]` are used instead of a `[params]` here.
    pub params_file: Option<PathBuf>,
    pub estimator: EstimatorConfig,
    pub source: SourceConfig,
    /// Simulated robot (kind = "sim"); its true parameters are `[params]`.
    pub sim: SimConfig,
    pub bus: BusConfig,
    pub mapping: MappingConfig,
    pub outputs: OutputsConfig,
    pub system: SystemConfig,
    /// `uhp-bridge`: the estimates over Zenoh and ROS 2 (not read by the daemon).
    pub bridge: crate::bridge_config::BridgeConfig,
    /// This robot's name in every MCAP file's metadata record (datasets
    /// partition by it): letters, digits, `.`, `_`, `-`. Empty: the host name.
    pub robot_id: String,
    /// Extra key-values for every MCAP file's metadata record (for example a
    /// pseudonymous `patient_id` set by the session's front end).
    pub metadata: std::collections::BTreeMap<String, String>,
    /// Directory of the configuration file (relative paths resolve against it).
    #[serde(skip)]
    pub base_dir: PathBuf,
    /// File name and text, to locate errors found later (DBC, mapping).
    #[serde(skip)]
    pub file: String,
    #[serde(skip)]
    pub text: String,
}

/// Where the example configurations are, for a file that is not there.
pub const EXAMPLE_CONFIGS: &str = "an example configuration (the simulated robot) is \
config/sim.toml in a checkout of uhp, /usr/share/doc/uhp-daemon/examples/sim.toml with the \
Debian package (the robot's own: /etc/uhp/uhp.toml), and `uhp.example_config()` in Python";

impl Config {
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError {
            file: file.clone(),
            line: None,
            key: String::new(),
            message: match e.kind() {
                std::io::ErrorKind::NotFound => format!("cannot read: {e}; {EXAMPLE_CONFIGS}"),
                _ => format!("cannot read: {e}"),
            },
        })?;
        let mut c = Config::parse(&text, &file)?;
        c.base_dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        if let Some(pf) = c.params_file.clone() {
            c.params = c.load_params_file(&pf)?;
        }
        Ok(c)
    }

    /// The table `key` as the file writes it (None where it does not).
    fn written_table(&self, key: &str) -> Option<toml::Table> {
        let mut t = toml::from_str::<toml::Table>(&self.text).ok()?;
        match t.remove(key)? {
            toml::Value::Table(v) => Some(v),
            _ => None,
        }
    }

    /// The `[params]` of a parameter file, checked like the configuration's own.
    fn load_params_file(&self, rel: &Path) -> Result<Params, ConfigError> {
        if self.written_table("params").is_some_and(|p| !p.is_empty()) {
            return Err(self.error_at(
                "params_file",
                "give the parameters either in [params] or in params_file, not both".into(),
            ));
        }
        let path = self.base_dir.join(rel);
        let text = std::fs::read_to_string(&path).map_err(|e| {
            self.error_at(
                "params_file",
                format!("cannot read {}: {e}", path.display()),
            )
        })?;
        let pf = path.display().to_string();
        let f: crate::params_file::ParamsFile = toml::from_str(&text).map_err(|e| ConfigError {
            file: pf.clone(),
            line: e.span().map(|s| line_of_offset(&text, s.start)),
            key: key_at(&text, e.span().map(|s| s.start)),
            message: e.message().trim().to_string(),
        })?;
        let model = uhp_kin::Model::new(f.params).map_err(|e| ConfigError {
            file: pf,
            line: locate(&text, &format!("params.{}", param_key(&e))),
            key: format!("params.{}", param_key(&e)),
            message: e.to_string(),
        })?;
        uhp_dyn::estimator::Estimator::new(model, self.estimator)
            .map_err(|e| self.error_at("params_file", e.to_string()))?;
        Ok(f.params)
    }

    pub fn parse(text: &str, file: &str) -> Result<Config, ConfigError> {
        let mut c: Config = toml::from_str(text).map_err(|e| {
            let line = e.span().map(|s| line_of_offset(text, s.start));
            ConfigError {
                file: file.to_string(),
                line,
                key: key_at(text, e.span().map(|s| s.start)),
                message: e.message().trim().to_string(),
            }
        })?;
        c.file = file.to_string();
        c.text = text.to_string();
        c.validate()
            .map_err(|(key, message)| c.error_at(&key, message))?;
        Ok(c)
    }

    /// The model of `[params]` (checked by `parse`; an error here names the key).
    pub fn model(&self) -> Result<uhp_kin::Model, ConfigError> {
        uhp_kin::Model::new(self.params).map_err(|e| {
            let key = format!("params.{}", param_key(&e));
            self.error_at(&key, e.to_string())
        })
    }

    /// An error about `key` (dotted), located in this file.
    pub fn error_at(&self, key: &str, message: String) -> ConfigError {
        ConfigError {
            file: self.file.clone(),
            line: locate(&self.text, key),
            key: key.to_string(),
            message,
        }
    }

    pub fn dbc_path(&self) -> PathBuf {
        self.base_dir.join(&self.bus.dbc)
    }

    pub fn source_path(&self) -> Option<PathBuf> {
        self.source.path.as_ref().map(|p| self.base_dir.join(p))
    }

    /// Range checks that serde cannot express. Returns (dotted key, problem).
    fn validate(&self) -> Result<(), (String, String)> {
        if let Err(e) = self.params.validate() {
            let key = param_key(&e);
            let key = if key.is_empty() {
                "params".to_string()
            } else {
                format!("params.{key}")
            };
            return Err((key, e.to_string()));
        }
        if let Err(e) = self.estimator.validate() {
            return Err((format!("estimator.{}", e.setting()), e.to_string()));
        }
        let m = &self.mapping;
        let positive = [
            (
                "mapping.encoder_increments_per_rev",
                m.encoder_increments_per_rev,
            ),
            ("mapping.torque_per_ma", m.torque_per_ma),
            ("mapping.rated_torque_nm", m.rated_torque_nm),
            ("mapping.pot_mm_per_mv", m.pot_mm_per_mv),
            (
                "mapping.inclinometer_rad_per_unit",
                m.inclinometer_rad_per_unit,
            ),
            ("mapping.force_n_per_unit", m.force_n_per_unit),
        ];
        for (k, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err((k.into(), format!("must be finite and positive, got {v}")));
            }
        }
        for (k, v) in [
            ("mapping.encoder_zero", m.encoder_zero),
            ("mapping.pot_offset_mm", m.pot_offset_mm),
        ] {
            if !v.iter().all(|x| x.is_finite()) {
                return Err((k.into(), "must be finite".into()));
            }
        }
        if !(m.inclinometer.is_empty() || m.inclinometer.len() == 2) {
            return Err((
                "mapping.inclinometer".into(),
                "needs 2 signals (roll, pitch) or none".into(),
            ));
        }
        if !(m.force.is_empty() || m.force.len() == 3) {
            return Err((
                "mapping.force".into(),
                "needs 3 signals (x, y, z) or none".into(),
            ));
        }
        // One signal, one meaning: the same signal for both motors (or for a
        // motor and a potentiometer) would make two channels one.
        let mut seen: Vec<(String, &str)> = Vec::new();
        let lists: [(&str, &[String]); 7] = [
            ("position", &m.position),
            ("current", &m.current),
            ("torque_actual", &m.torque_actual),
            ("statusword", &m.statusword),
            ("potentiometer", &m.potentiometer),
            ("inclinometer", &m.inclinometer),
            ("force", &m.force),
        ];
        for (key, list) in lists {
            for (i, sig) in list.iter().enumerate() {
                if let Some((first, _)) = seen.iter().find(|(_, s)| *s == sig.as_str()) {
                    return Err((
                        format!("mapping.{key}"),
                        format!("`{sig}` is mapped twice: as {first} and as {key}[{i}]"),
                    ));
                }
                seen.push((format!("{key}[{i}]"), sig));
            }
        }
        let b = &self.bus;
        if b.period_us == 0 {
            return Err(("bus.period_us".into(), "must be positive".into()));
        }
        if b.cycle_timeout_us == 0 {
            return Err(("bus.cycle_timeout_us".into(), "must be positive".into()));
        }
        if !(2..=255).contains(&b.sync_counter_max) {
            return Err(("bus.sync_counter_max".into(), "must be in 2..=255".into()));
        }
        if b.silent_after_ms as u64 * 1000 <= b.period_us as u64 {
            return Err((
                "bus.silent_after_ms".into(),
                format!(
                    "must be longer than one cycle (bus.period_us = {} us): otherwise every cycle comes after silence",
                    b.period_us
                ),
            ));
        }
        let o = &self.outputs;
        if o.iceoryx2_root.as_ref().is_some_and(|r| !r.is_absolute()) {
            return Err((
                "outputs.iceoryx2_root".into(),
                "must be an absolute path".into(),
            ));
        }
        service_name_problem(&o.service)
            .and_then(|()| {
                service_name_problem(&diagnostics_service(&o.service))
                    .map_err(|m| format!("with `/diagnostics` (the diagnostics service): {m}"))
            })
            .and_then(|()| {
                service_name_problem(&loss_report_service(&o.service)).map_err(|m| {
                    format!("with `{LOSS_REPORT_SUFFIX}` (the subscribers' loss reports): {m}")
                })
            })
            .map_err(|m| ("outputs.service".to_string(), m))?;
        file_prefix_problem(&o.mcap_prefix).map_err(|m| ("outputs.mcap_prefix".to_string(), m))?;
        for (key, v, max) in [
            (
                "outputs.subscriber_buffer",
                o.subscriber_buffer,
                MAX_SUBSCRIBER_BUFFER,
            ),
            (
                "outputs.max_subscribers",
                o.max_subscribers,
                MAX_SUBSCRIBERS,
            ),
            ("outputs.log_queue", o.log_queue, MAX_LOG_QUEUE),
        ] {
            if !(1..=max).contains(&v) {
                return Err((key.into(), format!("must be in 1..={max}, got {v}")));
            }
        }
        if o.subscriber_buffer * o.max_subscribers > MAX_SUBSCRIBER_SAMPLES {
            return Err((
                "outputs.subscriber_buffer".into(),
                format!(
                    "subscriber_buffer x max_subscribers = {} samples of shared memory; at most {MAX_SUBSCRIBER_SAMPLES}",
                    o.subscriber_buffer * o.max_subscribers
                ),
            ));
        }
        if !(1024..=MAX_CHUNK_BYTES).contains(&o.chunk_bytes) {
            return Err((
                "outputs.chunk_bytes".into(),
                format!("must be in 1024..={MAX_CHUNK_BYTES}, got {}", o.chunk_bytes),
            ));
        }
        if o.flush_ms == 0 {
            return Err(("outputs.flush_ms".into(), "must be positive".into()));
        }
        for (key, v) in [
            ("outputs.rotate_mib", o.rotate_mib),
            ("outputs.rotate_s", o.rotate_s),
        ] {
            if v == 0 {
                return Err((key.into(), "must be positive (a rotation limit)".into()));
            }
        }
        if !(0..=99).contains(&self.system.realtime_priority) {
            return Err((
                "system.realtime_priority".into(),
                "must be in 0..=99".into(),
            ));
        }
        let cpus = &self.system.cpus;
        if let Some(c) = cpus.iter().find(|&&c| c >= CPU_SETSIZE) {
            return Err((
                "system.cpus".into(),
                format!("CPU {c} is out of range 0..{CPU_SETSIZE}"),
            ));
        }
        if (1..cpus.len()).any(|i| cpus[..i].contains(&cpus[i])) {
            return Err(("system.cpus".into(), "lists a CPU twice".into()));
        }
        match self.source.kind {
            SourceKind::Candump | SourceKind::Mcap if self.source.path.is_none() => {
                return Err(("source.path".into(), "a replay source needs a path".into()));
            }
            SourceKind::Socketcan if self.source.interface.is_empty() => {
                return Err(("source.interface".into(), "must name an interface".into()));
            }
            _ => {}
        }
        if self.source.bitrate == 0 {
            return Err(("source.bitrate".into(), "must be positive".into()));
        }
        // The bridge's defaults (full rate at 1 kHz) need not fit a bus of
        // another rate the file never meant for the bridge: only a written
        // [bridge] table is checked against the cycle rate.
        if self.written_table("bridge").is_some() {
            self.bridge.validate(1e6 / b.period_us as f64)?;
        }
        Ok(())
    }
}

/// glibc's cpu_set_t holds CPUs 0..1024.
const CPU_SETSIZE: usize = 1024;

/// Records the MCAP queue may hold (about 8 s at 1 kHz; each slot is a
/// `LogRecord` of about 600 bytes once cycled: at most ~40 MiB of RSS).
pub const MAX_LOG_QUEUE: usize = 65_536;
/// Seconds of writer stall the default `outputs.log_queue` covers without a
/// lost record (8,192 records a second: a 1 kHz bus's ~8,000).
pub const LOG_QUEUE_STALL_S: usize = 3;
/// Samples a subscriber may queue.
pub const MAX_SUBSCRIBER_BUFFER: usize = 65_536;
pub const MAX_SUBSCRIBERS: usize = 64;
/// subscriber_buffer x max_subscribers: iceoryx2 sizes its shared memory by
/// it (about 600 bytes a sample: at most ~150 MiB).
pub const MAX_SUBSCRIBER_SAMPLES: usize = 1 << 18;
/// An uncompressed MCAP chunk (well below what the log reader accepts back).
pub const MAX_CHUNK_BYTES: u64 = 64 << 20;
/// iceoryx2's limit on a service name.
pub const MAX_SERVICE_NAME: usize = 255;

/// The diagnostics service that goes with the estimate service `service`.
pub fn diagnostics_service(service: &str) -> String {
    format!("{service}/diagnostics")
}

/// Appended to the estimate service's name for the subscribers' loss reports.
pub const LOSS_REPORT_SUFFIX: &str = "/subscriber_losses";

/// The service on which subscribers report their losses to the daemon
/// publishing on `service`.
pub fn loss_report_service(service: &str) -> String {
    format!("{service}{LOSS_REPORT_SUFFIX}")
}

/// Why `name` cannot be an iceoryx2 service name (that of the event service too).
pub fn service_name_problem(name: &str) -> Result<(), String> {
    if name.is_empty() {
        return Err("must not be empty".into());
    }
    if name.len() > MAX_SERVICE_NAME {
        return Err(format!(
            "{} bytes long; iceoryx2 allows at most {MAX_SERVICE_NAME}",
            name.len()
        ));
    }
    if let Some(c) = name.chars().find(|c| !(c.is_ascii_graphic() || *c == ' ')) {
        return Err(format!(
            "contains {c:?}: only printable ASCII characters are allowed"
        ));
    }
    if name.starts_with("iox2://") {
        return Err("the prefix iox2:// is iceoryx2's own".into());
    }
    Ok(())
}

/// Why `prefix` cannot start a log file name in `mcap_dir`.
pub fn file_prefix_problem(prefix: &str) -> Result<(), String> {
    if prefix.is_empty() || prefix.len() > 64 {
        return Err("must be 1 to 64 characters".into());
    }
    if prefix.starts_with('.')
        || !prefix
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"._-".contains(&b))
    {
        return Err(format!(
            "`{prefix}`: a file name prefix of letters, digits, `.`, `_` and `-`, not starting with `.` (directories go in mcap_dir)"
        ));
    }
    Ok(())
}

fn param_key(e: &uhp_kin::ParamError) -> String {
    e.key().to_string()
}

fn line_of_offset(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())]
        .bytes()
        .filter(|&b| b == b'\n')
        .count()
        + 1
}

/// The key written on the line of `offset`, for toml's own errors.
fn key_at(text: &str, offset: Option<usize>) -> String {
    let Some(o) = offset else {
        return String::new();
    };
    let start = text[..o.min(text.len())]
        .rfind('\n')
        .map(|i| i + 1)
        .unwrap_or(0);
    let line = text[start..].lines().next().unwrap_or("");
    line.split('=')
        .next()
        .unwrap_or("")
        .trim()
        .trim_matches(['[', ']'])
        .to_string()
}

/// Line of a dotted key (`section.key`, array index and sub-keys ignored)
/// in the document, or of its section header.
pub fn locate(text: &str, dotted: &str) -> Option<usize> {
    let doc = toml::de::DeTable::parse(text).ok()?;
    let mut table = doc.get_ref();
    let mut found = None;
    for part in dotted.split('.') {
        let part = part.split('[').next().unwrap_or(part);
        let (k, v) = table.iter().find(|(k, _)| k.get_ref().as_ref() == part)?;
        found = Some(k.span().start);
        match v.get_ref() {
            toml::de::DeValue::Table(t) => table = t,
            _ => break,
        }
    }
    found.map(|o| line_of_offset(text, o))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_file_is_the_defaults() {
        let c = Config::parse("", "x.toml").unwrap();
        assert_eq!(c.mapping.encoder_increments_per_rev, 16384.0);
        assert_eq!(c.params, Params::default());
    }

    #[test]
    fn unknown_key_names_line_and_key() {
        let e = Config::parse("[bus]\nperiod_us = 1000\nperiod_ms = 1\n", "x.toml").unwrap_err();
        assert_eq!(e.line, Some(3), "{e}");
        assert_eq!(e.key, "period_ms");
        assert!(
            e.message
                .starts_with("unknown field `period_ms`, expected one of"),
            "{e}"
        );
    }

    #[test]
    fn wrong_type_names_line() {
        let e = Config::parse("[outputs]\n\nflush_ms = \"soon\"\n", "x.toml").unwrap_err();
        assert_eq!(e.line, Some(3), "{e}");
        assert_eq!(e.key, "flush_ms");
        assert_eq!(e.message, "invalid type: string \"soon\", expected u64");
    }

    #[test]
    fn bad_value_names_line_and_key() {
        let e = Config::parse(
            "[source]\nkind = \"sim\"\n[mapping]\n# gain\npot_mm_per_mv = -1.0\n",
            "x.toml",
        )
        .unwrap_err();
        assert_eq!(e.line, Some(5), "{e}");
        assert_eq!(e.key, "mapping.pot_mm_per_mv");
        let e = Config::parse("[params]\nl6 = 0.0\n", "x.toml").unwrap_err();
        assert_eq!((e.line, e.key.as_str()), (Some(2), "params.l6"), "{e}");
        let e = Config::parse("[estimator]\n\nmax_gap = -1.0\n", "x.toml").unwrap_err();
        assert_eq!(
            (e.line, e.key.as_str()),
            (Some(3), "estimator.max_gap"),
            "{e}"
        );
    }

    #[test]
    fn each_zero_rotation_limit_names_its_own_line_and_key() {
        for (text, line, key) in [
            ("[outputs]\nrotate_mib = 0\n", 2, "outputs.rotate_mib"),
            ("[outputs]\n\nrotate_s = 0\n", 3, "outputs.rotate_s"),
            ("[outputs]\nflush_ms = 0\n", 2, "outputs.flush_ms"),
        ] {
            let e = Config::parse(text, "x.toml").unwrap_err();
            assert_eq!((e.line, e.key.as_str()), (Some(line), key), "{text}: {e}");
        }
    }

    #[test]
    fn system_keys() {
        let c = Config::parse(
            "[system]\nrealtime_priority = 80\nlock_memory = true\ncpus = [1]\n",
            "x.toml",
        )
        .unwrap();
        assert_eq!(
            c.system,
            SystemConfig {
                realtime_priority: 80,
                lock_memory: true,
                cpus: vec![1],
            }
        );
        assert_eq!(
            Config::parse("", "x.toml").unwrap().system,
            SystemConfig::default()
        );
        for (text, line, key) in [
            (
                "[system]\n\nrealtime_priority = 100\n",
                3,
                "system.realtime_priority",
            ),
            (
                "[system]\nrealtime_priority = -1\n",
                2,
                "system.realtime_priority",
            ),
            ("[system]\ncpus = [0, 1024]\n", 2, "system.cpus"),
            ("[system]\ncpus = [1, 1]\n", 2, "system.cpus"),
        ] {
            let e = Config::parse(text, "x.toml").unwrap_err();
            assert_eq!((e.line, e.key.as_str()), (Some(line), key), "{text}: {e}");
        }
        // Type errors come from toml, with the line.
        let e = Config::parse("[system]\ncpus = [-1]\n", "x.toml").unwrap_err();
        assert_eq!(e.line, Some(2), "{e}");
        let e = Config::parse("[system]\nlock_memory = \"yes\"\n", "x.toml").unwrap_err();
        assert_eq!(e.line, Some(2), "{e}");
    }
}
