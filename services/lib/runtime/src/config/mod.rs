//! The deployment configuration: one TOML describes the set (processes,
//! cores, priorities, rates, sensors, staleness bounds). Unknown keys are
//! errors that name the file, line and key.
//!
//! ```
//! use rollo_runtime::config::Deployment;
//! let d: Deployment = Deployment::parse("period_us = 500\n[controller]\nphase_us = 100\n", "x.toml").unwrap();
//! assert_eq!(d.period_us, 500);
//! let err = Deployment::parse("[controller]\nphase = 1\n", "x.toml").unwrap_err().to_string();
//! assert!(err.contains("x.toml") && err.contains("phase"));
//! let flat = "[rotors]\narm = 0.15\ntilt_deg = 0\ntorque_coefficient = 0.016\nthrust_min = 0\nthrust_max = 6\n";
//! let err = Deployment::parse(flat, "robot.toml").unwrap_err().to_string();
//! assert!(err.contains("robot.toml") && err.contains("rotors") && err.contains("rank"));
//! ```

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::process::Process;
use crate::rt::RealtimePlan;
use crate::scenario::ScenarioConfig;

mod error;
mod sections;
pub use error::{ConfigError, Invalid, invalid};
pub use sections::*;

/// The deployment: everything about the set except the scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Deployment {
    /// The scenario a set of this deployment runs when the command line
    /// names none (`--scenario`); absent: `paper-trajectory`. The robot's
    /// files name the robot preset, so that a robot never starts on the
    /// paper's unbounded actuators by default.
    pub scenario: Option<String>,
    /// Control period (µs).
    pub period_us: u64,
    /// How the chain's events wake their listeners: `socket` (iceoryx2's
    /// default) or `semaphore` (cheaper wake-ups; see
    /// [`crate::ipc::EventKind`]).
    pub events: crate::ipc::EventKind,
    /// Per-process pinning and priority, by process (`[processes.NAME]`;
    /// a name that is no [`Process`] is refused, naming it).
    pub processes: BTreeMap<Process, RealtimePlan>,
    /// Apply `processes`' plans in lockstep too (default false). A lockstep
    /// set's time is the step, so it gains nothing from SCHED_FIFO, and a
    /// lockstep plant whose chain runs inside its notify never blocks: at
    /// FIFO on a shared core, several such sets starve each other's chain.
    /// So by default a lockstep set runs unpinned under the normal
    /// scheduler ([`Self::for_lockstep`]).
    pub lockstep_realtime: bool,
    /// Hold the kernel's CPU latency QoS (`/dev/cpu_dma_latency`) at this
    /// many µs for the run's life (the launcher, or the `rollo-pm-qos`
    /// unit under systemd): no core enters an idle state slower to leave
    /// than this, so wake-ups do not pay to leave a deep halt, at the cost
    /// of power and heat. 0 by default (as in `deploy/sim.toml` and
    /// `robot.toml`); `"off"`: not held ([`crate::pm_qos`]).
    #[serde(with = "crate::pm_qos::setting")]
    pub cpu_dma_latency_us: Option<u32>,
    /// Plant settings.
    pub plant: PlantConfig,
    /// Estimator settings.
    pub estimator: EstimatorConfig,
    /// Controller settings.
    pub controller: ControllerConfig,
    /// Allocator settings.
    pub allocator: AllocatorConfig,
    /// Terrain-map server settings.
    pub terrain_map: TerrainMapConfig,
    /// The robot's rotors; when absent, the scenario's (MODEL.md's default).
    pub rotors: Option<RotorConfig>,
    /// What the launcher does when a process dies.
    pub supervisor: SupervisorConfig,
    /// Failure injection in the set's publishers (`[[faults]]`; none by default).
    pub faults: Vec<crate::faults::FaultSpec>,
    /// The Zenoh gateway (`rollo up --gateway`).
    pub gateway: GatewayConfig,
    /// The recorder (`rollo up --record`).
    pub recorder: RecorderConfig,
    /// The PX4 flight controller (the `rollo-px4` driver); absent: none.
    pub px4: Option<rollo_px4::Px4Config>,
    /// The ROS 2 bridge (`rollo up --ros2`).
    pub ros2: rollo_ros2_msgs::Ros2Config,
}

/// Lays `over` on `base`: tables merged key by key, anything else replaced.
fn merge_tables(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge_tables(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

impl Default for Deployment {
    fn default() -> Self {
        Self {
            scenario: None,
            cpu_dma_latency_us: Some(0),
            period_us: 1000,
            events: crate::ipc::EventKind::Socket,
            processes: BTreeMap::new(),
            lockstep_realtime: false,
            plant: PlantConfig::default(),
            estimator: EstimatorConfig::default(),
            controller: ControllerConfig::default(),
            allocator: AllocatorConfig::default(),
            terrain_map: TerrainMapConfig::default(),
            rotors: None,
            supervisor: SupervisorConfig::default(),
            faults: Vec::new(),
            gateway: GatewayConfig::default(),
            recorder: RecorderConfig::default(),
            px4: None,
            ros2: rollo_ros2_msgs::Ros2Config::default(),
        }
    }
}

impl Deployment {
    /// Parses a deployment TOML; errors name `origin`, the line and the key.
    pub fn parse(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let d: Self = toml::from_str(text).map_err(|e| ConfigError::syntax(origin, text, &e))?;
        d.validate().map_err(|invalid| ConfigError::Value {
            file: origin.to_string(),
            invalid,
        })?;
        Ok(d)
    }

    /// Parses the deployment file `text` (named `origin` in errors) laid
    /// over the deployment `base` (named `base_origin`): each key the file
    /// sets replaces the base's, tables merged key by key — a file with
    /// only `[controller] phase_us = 300` keeps the base's real-time plans,
    /// and `[processes.plant] core = 0` changes the plant's core alone.
    /// Arrays (`[[faults]]`, `gateway.out`) are replaced whole. A wrong key
    /// or type is named with the file's line, as [`Self::parse`] does.
    pub fn parse_over(
        base: &str,
        base_origin: &str,
        text: &str,
        origin: &str,
    ) -> Result<Self, ConfigError> {
        // The file alone first: its errors keep their lines.
        toml::from_str::<Self>(text).map_err(|e| ConfigError::syntax(origin, text, &e))?;
        let mut merged: toml::Table = base
            .parse()
            .map_err(|e| ConfigError::syntax(base_origin, base, &e))?;
        let over: toml::Table = text
            .parse()
            .map_err(|e| ConfigError::syntax(origin, text, &e))?;
        merge_tables(&mut merged, over);
        let both = format!("{origin} over {base_origin}");
        let d: Self = toml::Value::Table(merged)
            .try_into()
            .map_err(|e: toml::de::Error| ConfigError::Syntax {
                file: both,
                line: None,
                message: e.to_string(),
            })?;
        d.validate().map_err(|invalid| ConfigError::Value {
            file: format!("{origin} (over {base_origin})"),
            invalid,
        })?;
        Ok(d)
    }

    /// Loads a deployment file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            file: format!("deployment file {file}"),
            source,
        })?;
        Self::parse(&text, &file)
    }

    /// The deployment a lockstep set runs: unless `lockstep_realtime`,
    /// every process unpinned under the normal scheduler without locked
    /// memory. Returns whether the plans were dropped.
    pub fn for_lockstep(&mut self) -> bool {
        if self.lockstep_realtime {
            return false;
        }
        for plan in self.processes.values_mut() {
            *plan = RealtimePlan::default();
        }
        true
    }

    /// Checks ranges; each error names the key.
    pub fn validate(&self) -> Result<(), Invalid> {
        use rollo_model::simulation::Scenario;
        if let Some(s) = &self.scenario
            && !Scenario::NAMES.contains(&s.as_str())
        {
            return Err(invalid(
                "scenario",
                format!(
                    "`{s}` is not known; choose one of {}",
                    Scenario::NAMES.join(", ")
                ),
            ));
        }
        if !(10..=1_000_000).contains(&self.period_us) {
            return Err(invalid(
                "period_us",
                format!("{} µs is outside 10 µs – 1 s", self.period_us),
            ));
        }
        let g = &self.gateway;
        for t in &g.out {
            if !GATEWAY_OUT.contains(&t.as_str()) {
                return Err(invalid(
                    "gateway.out",
                    format!(
                        "`{t}` may not be relayed out (allowed: {})",
                        GATEWAY_OUT.join(", ")
                    ),
                ));
            }
        }
        for t in &g.inbound {
            if !GATEWAY_IN.contains(&t.as_str()) {
                return Err(invalid(
                    "gateway.inbound",
                    format!(
                        "`{t}` may not be relayed in (allowed: {}; never wrench requests, rotor commands or IMU samples)",
                        GATEWAY_IN.join(", ")
                    ),
                ));
            }
        }
        if !(g.out_rate_hz.is_finite() && g.out_rate_hz > 0.0 && g.out_rate_hz <= 100.0) {
            return Err(invalid(
                "gateway.out_rate_hz",
                format!(
                    "{} must be in (0, 100] (the gateway looks every 10 ms and sends the newest sample)",
                    g.out_rate_hz
                ),
            ));
        }
        if g.robot.is_empty()
            || !g
                .robot
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
        {
            return Err(invalid(
                "gateway.robot",
                format!(
                    "`{}` must be letters, digits, - or _ (it is a key-expression chunk)",
                    g.robot
                ),
            ));
        }
        if g.user.is_some() != g.password.is_some() {
            return Err(invalid(
                "gateway.password",
                "needs `gateway.user` too, and the other way round: give both or neither",
            ));
        }
        for (name, p) in &self.processes {
            if !(0..=99).contains(&p.priority) {
                return Err(invalid(
                    format!("processes.{name}.priority"),
                    format!("{} is outside 0–99", p.priority),
                ));
            }
        }
        if self.plant.substeps == 0 {
            return Err(invalid("plant.substeps", "must be at least 1"));
        }
        let rate = 1e6 / self.period_us as f64;
        let ratio = rate / self.plant.fix_rate_hz;
        let positive = self.plant.fix_rate_hz.is_finite() && self.plant.fix_rate_hz > 0.0;
        if !positive || (ratio - ratio.round()).abs() > 1e-9 || ratio < 1.0 {
            return Err(invalid(
                "plant.fix_rate_hz",
                format!(
                    "{} Hz must be positive and divide the control rate {rate} Hz",
                    self.plant.fix_rate_hz
                ),
            ));
        }
        for (key, v) in [
            ("plant.gyro_noise_std", self.plant.gyro_noise_std),
            ("plant.accel_noise_std", self.plant.accel_noise_std),
            ("plant.fix_position_std", self.plant.fix_position_std),
            ("plant.fix_orientation_std", self.plant.fix_orientation_std),
            (
                "estimator.assumed_gyro_noise_std",
                self.estimator.assumed_gyro_noise_std,
            ),
            (
                "estimator.assumed_gyro_bias_walk",
                self.estimator.assumed_gyro_bias_walk,
            ),
            (
                "estimator.assumed_accel_noise_std",
                self.estimator.assumed_accel_noise_std,
            ),
            (
                "estimator.assumed_accel_bias_walk",
                self.estimator.assumed_accel_bias_walk,
            ),
            (
                "estimator.initial_gyro_bias_std",
                self.estimator.initial_gyro_bias_std,
            ),
            (
                "estimator.initial_accel_bias_std",
                self.estimator.initial_accel_bias_std,
            ),
            (
                "estimator.max_taylor_distance_m",
                self.estimator.max_taylor_distance_m,
            ),
            (
                "controller.max_taylor_distance_m",
                self.controller.max_taylor_distance_m,
            ),
            ("recorder.split_s", self.recorder.split_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(invalid(
                    key,
                    format!("must be finite and non-negative, got {v}"),
                ));
            }
        }
        for (key, v) in [
            (
                "controller.stale_estimate_cycles",
                self.controller.stale_estimate_cycles,
            ),
            (
                "allocator.stale_wrench_cycles",
                self.allocator.stale_wrench_cycles,
            ),
            (
                "plant.stale_command_cycles",
                self.plant.stale_command_cycles,
            ),
        ] {
            if v == 0 {
                return Err(invalid(key, "must be at least 1"));
            }
        }
        for (i, f) in self.faults.iter().enumerate() {
            f.validate(i)?;
        }
        if let Some(r) = &self.rotors {
            r.geometry()
                .map_err(|e| invalid("rotors.*", e.to_string()))?;
        }
        if let Some(o) = self.terrain_map.inertial_origin
            && !o.iter().all(|v| v.is_finite())
        {
            return Err(invalid(
                "terrain_map.inertial_origin",
                format!("{o:?} is not a finite point (m)"),
            ));
        }
        if self.terrain_map.inertial_origin.is_some()
            && self.terrain_map.source != TerrainMapSource::Map
        {
            return Err(invalid(
                "terrain_map.inertial_origin",
                "only for `terrain_map.source = \"map\"`",
            ));
        }
        if self.terrain_map.source == TerrainMapSource::Map && self.terrain_map.map_file.is_none() {
            return Err(invalid(
                "terrain_map.map_file",
                "needed when `terrain_map.source = \"map\"`",
            ));
        }
        if let Some(p) = &self.px4 {
            p.validate()
                .map_err(|e| invalid(format!("px4.{}", e.key), e.message))?;
        }
        self.ros2
            .validate()
            .map_err(|e| invalid(format!("ros2.{}", e.key), e.message))?;
        if self.plant.command_wait_us >= self.period_us {
            return Err(invalid(
                "plant.command_wait_us",
                format!(
                    "{} µs must be below the period {} µs (the next tick)",
                    self.plant.command_wait_us, self.period_us
                ),
            ));
        }
        if self.controller.phase_us >= self.period_us {
            return Err(invalid(
                "controller.phase_us",
                format!(
                    "{} µs must be below the period {} µs",
                    self.controller.phase_us, self.period_us
                ),
            ));
        }
        Ok(())
    }

    /// The plan of process `p` (default: no pinning, normal scheduler).
    pub fn plan(&self, p: Process) -> RealtimePlan {
        self.processes.get(&p).copied().unwrap_or_default()
    }
}

/// Parses arbitrary text as a deployment and panics where the parser
/// accepts what it must not: the body of the `deployment` fuzz target
/// (`fuzz/`) and of its regression test. An accepted deployment validates
/// and survives a TOML round trip unchanged.
#[doc(hidden)]
pub fn exercise(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(d) = Deployment::parse(text, "fuzz.toml") {
        d.validate().expect("a parsed deployment validates");
        let again = toml::to_string(&d).expect("serialises");
        let back = Deployment::parse(&again, "round trip").expect("reparses");
        assert_eq!(d, back);
    }
}

/// Everything one run of the set needs: written by the launcher into the run
/// folder as `run.toml`, read by every process.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// The set's prefix (iceoryx2 domain and service-name prefix).
    pub prefix: String,
    /// Where every process writes its results.
    pub out_dir: PathBuf,
    /// Lockstep (deterministic, as fast as the chain) or real time.
    pub lockstep: bool,
    /// Run duration (s).
    pub duration_s: f64,
    /// Scenario name.
    pub scenario_name: String,
    /// The deployment.
    pub deployment: Deployment,
    /// The scenario.
    pub scenario: ScenarioConfig,
}

impl RunConfig {
    /// Loads a run file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            file: format!("run file {file}"),
            source,
        })?;
        let c: Self = toml::from_str(&text).map_err(|e| ConfigError::syntax(&file, &text, &e))?;
        c.deployment
            .validate()
            .map_err(|invalid| ConfigError::Value { file, invalid })?;
        Ok(c)
    }

    /// Writes it.
    pub fn save(&self, path: &Path) -> Result<(), crate::error::FileError> {
        use crate::error::FileError;
        let text = toml::to_string(self)
            .map_err(|e| FileError::format(path, None, format!("encoding: {e}")))?;
        std::fs::write(path, text).map_err(FileError::io("writing", path))
    }

    /// The period (ns).
    pub fn period_ns(&self) -> u64 {
        self.deployment.period_us * 1000
    }

    /// The period (s).
    pub fn period_s(&self) -> f64 {
        self.deployment.period_us as f64 * 1e-6
    }

    /// The scenario with the deployment's rotor geometry, if it gives one.
    pub fn scenario(&self) -> Result<rollo_model::simulation::Scenario, Invalid> {
        let mut s = self.scenario.build(&self.scenario_name)?;
        if let Some(r) = &self.deployment.rotors {
            s.rotors = r.geometry()?;
        }
        Ok(s)
    }

    /// The clock a process of this set checks a message's stamps against,
    /// now: in lockstep no message is refused for its wall-clock age
    /// ([`rollo_interfaces::validate::Now::lockstep`]).
    pub fn check_now(&self) -> rollo_interfaces::validate::Now {
        rollo_interfaces::validate::Now::of(crate::clock::now_ns(), self.lockstep)
    }

    /// Number of plant steps in the run.
    pub fn steps(&self) -> u64 {
        (self.duration_s / self.period_s()).round() as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_refused_run_file_names_itself_and_its_line() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("run.toml");
        std::fs::write(&path, "prefix = \"p\"\nlockstep = maybe\n").unwrap();
        match RunConfig::load(&path) {
            Err(ConfigError::Syntax { file, line, .. }) => {
                assert_eq!(file, path.display().to_string());
                assert_eq!(line, Some(2));
            }
            other => panic!("{:?}", other.map(|_| ())),
        }
        match RunConfig::load(&dir.path().join("none.toml")) {
            Err(e @ ConfigError::Read { .. }) => {
                assert!(e.to_string().starts_with("reading run file "), "{e}");
            }
            other => panic!("{:?}", other.map(|_| ())),
        }
    }

    #[test]
    fn a_refused_deployment_names_its_file_line_and_key_as_values() {
        match Deployment::parse("period_us = 1000\n[controller]\nphase = 1\n", "x.toml") {
            Err(ConfigError::Syntax {
                file,
                line,
                message,
            }) => {
                assert_eq!((file.as_str(), line), ("x.toml", Some(3)));
                assert!(message.contains("phase"), "{message}");
            }
            other => panic!("{other:?}"),
        }
        match Deployment::parse("period_us = 5\n", "x.toml") {
            Err(ConfigError::Value { file, invalid }) => {
                assert_eq!(file, "x.toml");
                assert_eq!(invalid.key, "period_us");
                assert!(invalid.message.contains("outside"), "{}", invalid.message);
            }
            other => panic!("{other:?}"),
        }
        // The sections' own checks carry their keys from the file's top.
        let key = |text: &str| {
            Deployment::parse(text, "k.toml")
                .unwrap_err()
                .key()
                .map(str::to_string)
        };
        assert_eq!(
            key("[[faults]]\ntopic = \"diagnostics\"\nkind = \"nan\"\nat_s = 1.0\ncount = 2\n"),
            Some("faults[0].topic".into())
        );
        assert_eq!(
            key("[ros2]\nimu_rate_hz = 1000\n"),
            Some("ros2.imu_rate_hz".into())
        );
        assert_eq!(
            key("[processes.plant]\npriority = 120\n"),
            Some("processes.plant.priority".into())
        );
        // Over another deployment: the key, and both files named.
        let e = Deployment::parse_over(
            "period_us = 1000\n",
            "base.toml",
            "[controller]\nphase_us = 2000\n",
            "over.toml",
        )
        .unwrap_err();
        assert_eq!(e.key(), Some("controller.phase_us"));
        assert!(
            e.to_string()
                .starts_with("over.toml (over base.toml): key `controller.phase_us`")
        );
        assert!(matches!(
            Deployment::load(Path::new("/nonexistent/deploy.toml")),
            Err(ConfigError::Read { .. })
        ));
    }
}
