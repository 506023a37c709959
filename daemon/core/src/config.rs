//! The daemon's TOML configuration: parsed, merged over the embedded default, validated.
//!
//! Every key exists in the embedded default (`configs/dual_panda.toml`); a user file may set any
//! subset. Unknown keys, wrong types, values out of range and missing files are refused with a
//! [`ConfigError`] naming the key and what is allowed.
//!
//! ```
//! let config = dgv_core::config::Config::embedded_default().unwrap();
//! assert_eq!(config.daemon.rate_hz, 20.0);
//! let err = dgv_core::config::Config::from_toml_str("[daemon]\nrate_hz = 5000.0\n", None)
//!     .unwrap_err();
//! assert_eq!(err.to_string(), "config key `daemon.rate_hz` = 5000 is out of range: allowed 1..=1000 (Hz)");
//! ```

use std::fmt;
use std::path::{Path, PathBuf};

use dgv_ipc::limits::{MAX_INCREMENT_SAMPLES, MAX_OBJECTS};
use serde::Deserialize;

/// The embedded default configuration text.
pub const EMBEDDED_DEFAULT: &str = include_str!("../../../configs/dual_panda.toml");

/// Directory the embedded default's relative paths resolve against, unless `DGV_CONFIG_DIR`
/// is set.
pub const BUILD_CONFIG_DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs");

/// A configuration that cannot be used.
#[derive(Debug, Clone, PartialEq)]
pub enum ConfigError {
    /// The file could not be read.
    Read {
        /// The file.
        path: PathBuf,
        /// The OS error.
        error: String,
    },
    /// Not valid TOML.
    Syntax {
        /// The parser's message (with line and column).
        message: String,
    },
    /// A key that the configuration does not have.
    UnknownKey {
        /// Dotted key.
        key: String,
        /// Keys allowed in that table.
        allowed: Vec<String>,
    },
    /// A value of the wrong TOML type.
    WrongType {
        /// Dotted key.
        key: String,
        /// The expected TOML type.
        expected: &'static str,
    },
    /// A value outside its range.
    OutOfRange {
        /// Dotted key.
        key: String,
        /// The value as written.
        value: String,
        /// The allowed range, in words.
        allowed: String,
    },
    /// A referenced file that does not exist or cannot be read.
    MissingFile {
        /// Dotted key.
        key: String,
        /// The resolved path.
        path: PathBuf,
    },
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ConfigError::Read { path, error } => {
                write!(f, "cannot read config file {}: {error}", path.display())
            }
            ConfigError::Syntax { message } => write!(f, "config is not valid TOML: {message}"),
            ConfigError::UnknownKey { key, allowed } => write!(
                f,
                "unknown config key `{key}` (allowed here: {})",
                allowed.join(", ")
            ),
            ConfigError::WrongType { key, expected } => {
                write!(f, "config key `{key}` must be {expected}")
            }
            ConfigError::OutOfRange { key, value, allowed } => write!(
                f,
                "config key `{key}` = {value} is out of range: allowed {allowed}"
            ),
            ConfigError::MissingFile { key, path } => write!(
                f,
                "config key `{key}`: file {} does not exist or is not readable",
                path.display()
            ),
        }
    }
}

impl std::error::Error for ConfigError {}

/// `[daemon]`
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DaemonSection {
    /// Service namespace.
    pub namespace: String,
    /// Planning rate (Hz).
    pub rate_hz: f64,
}

/// `[inputs]`
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputsSection {
    /// Joint state older than this → brake (ms).
    pub joint_state_max_age_ms: f64,
    /// Priors older than this → inherited and flagged (ms).
    pub priors_max_age_ms: f64,
    /// Priors older than this → hold (ms).
    pub priors_hold_after_ms: f64,
    /// Timestamps further in the future are rejected (ms).
    pub future_tolerance_ms: f64,
    /// An [`dgv_ipc::ActionProposal`] older than this → hold `proposal_stale` (ms).
    pub proposal_max_age_ms: f64,
    /// A proposal computed from a joint state more than this older than the newest → hold
    /// `proposal_outdated` (ms).
    pub proposal_joint_state_max_age_ms: f64,
}

/// Where the ΔΠ chunk of a cycle comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PlannerSource {
    /// dgvd's own GNN (`model.path`).
    Model,
    /// The newest [`dgv_ipc::ActionProposal`] on `<namespace>/action_proposal`.
    Proposal,
}

/// `[planner]`
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannerSection {
    /// Where the chunk comes from.
    pub source: PlannerSource,
    /// A plan starts at the driver's commanded point unless that is further than this from the
    /// measured position on some joint; then it starts at the measured position (rad).
    pub commanded_max_deviation_rad: f64,
}

/// `[graph]`
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GraphSection {
    /// Window length W (steps).
    pub window: usize,
    /// Most object nodes per step.
    pub max_objects: usize,
    /// Perturbation threshold τ.
    pub perturbation_threshold: f64,
    /// Joint–object edge distance (m).
    pub operating_distance_m: f64,
    /// Steps between full rebuilds without the local update.
    pub rebuild_period: u64,
}

/// `[model]`
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelSection {
    /// Model weights; `None` when the config says `""`.
    #[serde(deserialize_with = "empty_is_none")]
    pub path: Option<PathBuf>,
    /// Temporal attention (false: w/o STG). Unset (`None`): as the model file was trained.
    #[serde(default)]
    pub temporal: Option<bool>,
    /// GAT local subgraph update (false: w/o DSG). Unset: as the model file was trained.
    #[serde(default)]
    pub local_update: Option<bool>,
    /// Joint–object edges (false: w/o JOC). Unset: as the model file was trained.
    #[serde(default)]
    pub joint_object_edges: Option<bool>,
    /// Joint velocities in the joint nodes' features (false: zeroed, a policy that cannot
    /// copy the previous motion from them). Unset: as the model file was trained.
    #[serde(default)]
    pub joint_velocity: Option<bool>,
    /// Each grasp node carries its offset to the nearest graspable object. Unset: as the
    /// model file was trained.
    #[serde(default)]
    pub grasp_offset: Option<bool>,
    /// 0: most likely mode; otherwise the seed of mode sampling.
    pub sampling_seed: u64,
    /// Temporal ensembling: the last this many chunks are blended per period (1: off; at
    /// most the model's horizon).
    pub ensemble_chunks: usize,
    /// Weight `exp(−ensemble_decay · a)` of a chunk `a` cycles old (0: equal weights).
    pub ensemble_decay: f64,
}

/// The ablation switches a planner runs with: the config's where it sets them, the model
/// file's (its metadata `dgv.<switch>`) elsewhere.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AblationSwitches {
    /// Temporal attention (false: w/o STG).
    pub temporal: bool,
    /// GAT local subgraph update (false: w/o DSG).
    pub local_update: bool,
    /// Joint–object edges (false: w/o JOC).
    pub joint_object_edges: bool,
    /// Joint velocities in the joint nodes' features.
    pub joint_velocity: bool,
    /// Grasp nodes carry their offset to the nearest graspable object.
    pub grasp_offset: bool,
}

impl AblationSwitches {
    /// The full DGV: what an unset switch means without a model file.
    pub const FULL: Self = Self {
        temporal: true,
        local_update: true,
        joint_object_edges: true,
        joint_velocity: true,
        grasp_offset: false,
    };
}

impl ModelSection {
    /// The switches this section sets, the others taken from `trained`.
    pub fn switches_over(&self, trained: AblationSwitches) -> AblationSwitches {
        AblationSwitches {
            temporal: self.temporal.unwrap_or(trained.temporal),
            local_update: self.local_update.unwrap_or(trained.local_update),
            joint_object_edges: self.joint_object_edges.unwrap_or(trained.joint_object_edges),
            joint_velocity: self.joint_velocity.unwrap_or(trained.joint_velocity),
            grasp_offset: self.grasp_offset.unwrap_or(trained.grasp_offset),
        }
    }
}

/// `[robot]`
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSection {
    /// URDF file (it also fixes the base placement of the arms).
    pub urdf: PathBuf,
}

/// `[output]`
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputSection {
    /// Driver sample rate (Hz).
    pub sample_rate_hz: f64,
    /// Planning periods covered by one message.
    pub coverage_periods: f64,
}

/// `[safety]`
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SafetySection {
    /// Clearance kept between an arm and an object (m).
    pub collision_margin_m: f64,
    /// Clearance kept between the two arms, an arm and the other arm's mount included (m).
    pub inter_arm_margin_m: f64,
    /// Clearance kept between links of the same arm (m).
    pub self_collision_margin_m: f64,
}

/// `[realtime]`
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RealtimeSection {
    /// Lock all memory.
    pub lock_memory: bool,
    /// SCHED_FIFO priority, 0 for normal scheduling.
    pub priority: i32,
    /// CPUs to pin the loop thread to.
    pub cpu_affinity: Vec<usize>,
    /// Wake-up latency the CPUs are held at through `/dev/cpu_dma_latency` while dgvd runs
    /// (µs; 0 keeps them out of every idle state, as cyclictest does); -1 leaves them alone.
    pub cpu_dma_latency_us: i32,
}

/// `[access]`
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AccessSection {
    /// Deployment directory of the group access model (`dgv_ipc::access`); `None` when the
    /// config says `""`: iceoryx2's owner-only files, for processes of dgvd's user.
    #[serde(deserialize_with = "empty_is_none")]
    pub directory: Option<PathBuf>,
}

/// A validated configuration; relative paths already resolved.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// `[daemon]`
    pub daemon: DaemonSection,
    /// `[inputs]`
    pub inputs: InputsSection,
    /// `[planner]`
    pub planner: PlannerSection,
    /// `[graph]`
    pub graph: GraphSection,
    /// `[model]`
    pub model: ModelSection,
    /// `[robot]`
    pub robot: RobotSection,
    /// `[output]`
    pub output: OutputSection,
    /// `[safety]`
    pub safety: SafetySection,
    /// `[realtime]`
    pub realtime: RealtimeSection,
    /// `[access]`
    pub access: AccessSection,
}

fn empty_is_none<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<PathBuf>, D::Error> {
    let s = String::deserialize(d)?;
    Ok((!s.is_empty()).then(|| PathBuf::from(s)))
}

fn type_name(value: &toml::Value) -> &'static str {
    match value {
        toml::Value::String(_) => "a string",
        toml::Value::Integer(_) => "an integer",
        toml::Value::Float(_) => "a number",
        toml::Value::Boolean(_) => "a boolean",
        toml::Value::Datetime(_) => "a date-time",
        toml::Value::Array(_) => "an array",
        toml::Value::Table(_) => "a table",
    }
}

/// Merges `user` over `base`, refusing keys `base` lacks and values of another type. An
/// integer is accepted where the default is a float. Array elements take the type of the
/// default's first element when it has one.
/// Keys the embedded default leaves unset (their meaning then comes from elsewhere: the ablation
/// switches from the model file), all booleans.
const OPTIONAL_BOOLEAN_KEYS: [&str; 5] = [
    "model.temporal",
    "model.local_update",
    "model.joint_object_edges",
    "model.joint_velocity",
    "model.grasp_offset",
];

fn merge(base: &mut toml::Table, user: toml::Table, prefix: &str) -> Result<(), ConfigError> {
    for (key, value) in user {
        let dotted = if prefix.is_empty() {
            key.clone()
        } else {
            format!("{prefix}.{key}")
        };
        if !base.contains_key(&key) && OPTIONAL_BOOLEAN_KEYS.contains(&dotted.as_str()) {
            if !value.is_bool() {
                return Err(ConfigError::WrongType {
                    key: dotted,
                    expected: "boolean",
                });
            }
            base.insert(key, value);
            continue;
        }
        let Some(slot) = base.get_mut(&key) else {
            let optional = OPTIONAL_BOOLEAN_KEYS
                .iter()
                .filter_map(|k| k.strip_prefix(prefix)?.strip_prefix('.'))
                .filter(|k| !base.contains_key(*k))
                .map(String::from);
            let mut allowed: Vec<String> = base.keys().cloned().chain(optional).collect();
            allowed.sort();
            return Err(ConfigError::UnknownKey { key: dotted, allowed });
        };
        match (slot, value) {
            (toml::Value::Table(b), toml::Value::Table(u)) => merge(b, u, &dotted)?,
            (slot @ toml::Value::Float(_), toml::Value::Integer(i)) => *slot = toml::Value::Float(i as f64),
            (toml::Value::Array(b), toml::Value::Array(u)) => *b = u,
            (slot, value) if std::mem::discriminant(slot) == std::mem::discriminant(&value) => *slot = value,
            (slot, _) => {
                return Err(ConfigError::WrongType {
                    key: dotted,
                    expected: type_name(slot),
                })
            }
        }
    }
    Ok(())
}

fn parse_table(text: &str) -> Result<toml::Table, ConfigError> {
    text.parse::<toml::Table>().map_err(|e| ConfigError::Syntax {
        message: e.to_string().trim_end().to_owned(),
    })
}

fn check_range<T: PartialOrd + fmt::Display>(
    key: &str,
    value: T,
    min: T,
    max: T,
    allowed: &str,
) -> Result<(), ConfigError> {
    if value >= min && value <= max {
        Ok(())
    } else {
        Err(ConfigError::OutOfRange {
            key: key.to_owned(),
            value: value.to_string(),
            allowed: allowed.to_owned(),
        })
    }
}

impl Config {
    /// The embedded default, paths resolved against `$DGV_CONFIG_DIR` or [`BUILD_CONFIG_DIR`].
    pub fn embedded_default() -> Result<Self, ConfigError> {
        Self::from_toml_str("", None)
    }

    /// Loads `path`, merged over the embedded default; its relative paths resolve against the
    /// file's directory.
    pub fn from_file(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Read {
            path: path.to_owned(),
            error: e.to_string(),
        })?;
        let dir = path.parent().map(Path::to_owned).unwrap_or_default();
        Self::from_toml_str(&text, Some(&dir))
    }

    /// Parses `text` merged over the embedded default. Relative paths set by `text` resolve
    /// against `dir` (the working directory when `None`); those of the default against the
    /// default's directory.
    pub fn from_toml_str(text: &str, dir: Option<&Path>) -> Result<Self, ConfigError> {
        let mut table = parse_table(EMBEDDED_DEFAULT)?;
        let user = parse_table(text)?;
        let user_sets = |section: &str, key: &str| {
            user.get(section)
                .and_then(|s| s.as_table())
                .is_some_and(|s| s.contains_key(key))
        };
        let user_model = user_sets("model", "path");
        let user_urdf = user_sets("robot", "urdf");
        merge(&mut table, user, "")?;
        check_planner_source(&table)?;
        let mut config: Config = toml::Value::Table(table)
            .try_into()
            .map_err(|e: toml::de::Error| ConfigError::OutOfRange {
                key: "(config)".to_owned(),
                value: String::new(),
                allowed: e.message().to_owned(),
            })?;
        let default_dir = std::env::var_os("DGV_CONFIG_DIR")
            .map(PathBuf::from)
            .unwrap_or_else(|| PathBuf::from(BUILD_CONFIG_DIR));
        let user_dir = dir.map(Path::to_owned).unwrap_or_default();
        let resolve = |path: &Path, from_user: bool| {
            if path.is_absolute() {
                path.to_owned()
            } else if from_user {
                user_dir.join(path)
            } else {
                default_dir.join(path)
            }
        };
        config.robot.urdf = resolve(&config.robot.urdf, user_urdf);
        config.model.path = config.model.path.map(|p| resolve(&p, user_model));
        config.validate()?;
        Ok(config)
    }

    /// Planning period (ns).
    pub fn period_ns(&self) -> u64 {
        (1e9 / self.daemon.rate_hz).round() as u64
    }

    /// Driver sample period (ns).
    pub fn sample_period_ns(&self) -> u64 {
        (1e9 / self.output.sample_rate_hz).round() as u64
    }

    /// Samples per [`dgv_ipc::ActionIncrements`] message.
    pub fn samples_per_message(&self) -> usize {
        (self.output.coverage_periods * self.output.sample_rate_hz / self.daemon.rate_hz).ceil() as usize
    }

    fn validate(&self) -> Result<(), ConfigError> {
        if let Some(dir) = self.access.directory.as_ref().filter(|d| !d.is_absolute()) {
            return Err(ConfigError::OutOfRange {
                key: "access.directory".into(),
                value: format!("\"{}\"", dir.display()),
                allowed: "an absolute path, or \"\" for owner-only access".into(),
            });
        }
        dgv_ipc::check_namespace(&self.daemon.namespace).map_err(|_| ConfigError::OutOfRange {
            key: "daemon.namespace".into(),
            value: format!("\"{}\"", self.daemon.namespace),
            allowed: "1..=64 characters of [A-Za-z0-9_-], segments separated by '/'".into(),
        })?;
        check_range(
            "daemon.rate_hz",
            self.daemon.rate_hz,
            1.0,
            1000.0,
            "1..=1000 (Hz)",
        )?;
        let i = &self.inputs;
        check_range(
            "inputs.joint_state_max_age_ms",
            i.joint_state_max_age_ms,
            1.0,
            10_000.0,
            "1..=10000 (ms)",
        )?;
        check_range(
            "inputs.priors_max_age_ms",
            i.priors_max_age_ms,
            1.0,
            60_000.0,
            "1..=60000 (ms)",
        )?;
        check_range(
            "inputs.priors_hold_after_ms",
            i.priors_hold_after_ms,
            i.priors_max_age_ms,
            600_000.0,
            &format!("inputs.priors_max_age_ms ({})..=600000 (ms)", i.priors_max_age_ms),
        )?;
        check_range(
            "inputs.future_tolerance_ms",
            i.future_tolerance_ms,
            0.0,
            10_000.0,
            "0..=10000 (ms)",
        )?;
        check_range(
            "inputs.proposal_max_age_ms",
            i.proposal_max_age_ms,
            1.0,
            10_000.0,
            "1..=10000 (ms)",
        )?;
        check_range(
            "inputs.proposal_joint_state_max_age_ms",
            i.proposal_joint_state_max_age_ms,
            0.0,
            10_000.0,
            "0..=10000 (ms)",
        )?;
        check_range(
            "planner.commanded_max_deviation_rad",
            self.planner.commanded_max_deviation_rad,
            0.0,
            1.0,
            "0..=1 (rad; 0: always plan from the measured position)",
        )?;
        let g = &self.graph;
        check_range("graph.window", g.window, 1, 64, "1..=64 (steps)")?;
        check_range(
            "graph.max_objects",
            g.max_objects,
            1,
            MAX_OBJECTS,
            &format!("1..={MAX_OBJECTS}"),
        )?;
        check_range(
            "graph.perturbation_threshold",
            g.perturbation_threshold,
            1e-9,
            100.0,
            "(0, 100]",
        )?;
        check_range(
            "graph.operating_distance_m",
            g.operating_distance_m,
            1e-3,
            5.0,
            "0.001..=5 (m)",
        )?;
        check_range(
            "graph.rebuild_period",
            g.rebuild_period,
            1,
            10_000,
            "1..=10000 (steps)",
        )?;
        if let Some(path) = &self.model.path {
            check_file("model.path", path)?;
        }
        check_range(
            "model.ensemble_chunks",
            self.model.ensemble_chunks,
            1,
            64,
            "1..=64 (chunks; at most the model's horizon)",
        )?;
        check_range(
            "model.ensemble_decay",
            self.model.ensemble_decay,
            0.0,
            10.0,
            "0..=10 (per cycle of age)",
        )?;
        check_file("robot.urdf", &self.robot.urdf)?;
        let o = &self.output;
        check_range(
            "output.sample_rate_hz",
            o.sample_rate_hz,
            self.daemon.rate_hz,
            10_000.0,
            &format!("daemon.rate_hz ({})..=10000 (Hz)", self.daemon.rate_hz),
        )?;
        check_range("output.coverage_periods", o.coverage_periods, 1.0, 10.0, "1..=10")?;
        let samples = self.samples_per_message();
        if samples > MAX_INCREMENT_SAMPLES {
            let max_coverage = MAX_INCREMENT_SAMPLES as f64 * self.daemon.rate_hz / o.sample_rate_hz;
            return Err(ConfigError::OutOfRange {
                key: "output.coverage_periods".into(),
                value: o.coverage_periods.to_string(),
                allowed: format!(
                    "1..={max_coverage:.3} at this rate: coverage × sample_rate_hz / rate_hz \
                     = {samples} samples, the message holds {MAX_INCREMENT_SAMPLES}"
                ),
            });
        }
        check_range(
            "safety.collision_margin_m",
            self.safety.collision_margin_m,
            0.0,
            0.5,
            "0..=0.5 (m)",
        )?;
        check_range(
            "safety.inter_arm_margin_m",
            self.safety.inter_arm_margin_m,
            0.0,
            0.5,
            "0..=0.5 (m)",
        )?;
        check_range(
            "safety.self_collision_margin_m",
            self.safety.self_collision_margin_m,
            0.0,
            0.5,
            "0..=0.5 (m)",
        )?;
        let r = &self.realtime;
        check_range(
            "realtime.priority",
            r.priority,
            0,
            99,
            "0..=99 (0: no SCHED_FIFO)",
        )?;
        check_range(
            "realtime.cpu_dma_latency_us",
            r.cpu_dma_latency_us,
            -1,
            1_000_000,
            "-1..=1000000 (µs; -1: do not hold /dev/cpu_dma_latency)",
        )?;
        let cpus = std::thread::available_parallelism().map_or(1, |n| n.get()).max(1);
        for (index, &cpu) in r.cpu_affinity.iter().enumerate() {
            check_range(
                &format!("realtime.cpu_affinity[{index}]"),
                cpu,
                0,
                1023,
                &format!("0..=1023 (this machine has {cpus} CPUs)"),
            )?;
        }
        Ok(())
    }
}

/// `planner.source` is one of its names (serde's own message would not name the key).
fn check_planner_source(table: &toml::Table) -> Result<(), ConfigError> {
    let source = table
        .get("planner")
        .and_then(|p| p.get("source"))
        .and_then(|s| s.as_str())
        .unwrap_or_default();
    if matches!(source, "model" | "proposal") {
        Ok(())
    } else {
        Err(ConfigError::OutOfRange {
            key: "planner.source".into(),
            value: format!("\"{source}\""),
            allowed: "\"model\" or \"proposal\"".into(),
        })
    }
}

fn check_file(key: &str, path: &Path) -> Result<(), ConfigError> {
    match std::fs::File::open(path) {
        Ok(file) if file.metadata().is_ok_and(|m| m.is_file()) => Ok(()),
        _ => Err(ConfigError::MissingFile {
            key: key.to_owned(),
            path: path.to_owned(),
        }),
    }
}
