//! The deployment's sections, one type each: the plant's, the estimator's,
//! the controller's, the allocator's, the supervisor's, the rotors', the
//! terrain-map server's and the gateway's settings, with their defaults.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

/// Plant settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlantConfig {
    /// RK4 substeps per period.
    pub substeps: u32,
    /// Gyro white noise, standard deviation per sample (rad/s).
    pub gyro_noise_std: f64,
    /// Gyro bias (rad/s, body).
    pub gyro_bias: [f64; 3],
    /// Accelerometer white noise, standard deviation per sample (m/s²).
    pub accel_noise_std: f64,
    /// Accelerometer bias (m/s², body).
    pub accel_bias: [f64; 3],
    /// Pose-fix rate (Hz); must divide the control rate.
    pub fix_rate_hz: f64,
    /// Pose-fix position noise, standard deviation per axis (m).
    pub fix_position_std: f64,
    /// Pose-fix orientation noise, standard deviation per axis (rad).
    pub fix_orientation_std: f64,
    /// Seed of the sensor noise.
    pub seed: u64,
    /// Rotor commands older than this many periods are stale: the rotors
    /// fall to their lower bound (the ESCs' failsafe), real time only.
    pub stale_command_cycles: u64,
    /// Real time only: at a tick whose command has not come, the plant
    /// waits up to this long (µs after the tick, below one period) for it
    /// before holding the previous one — as a simulator in lockstep with
    /// its flight stack waits for its outputs (PX4 SITL's lockstep), so that
    /// runs over links of different latency step the same commands. 0 (the
    /// default): the world does not wait, as a real robot's does not.
    pub command_wait_us: u64,
}

impl Default for PlantConfig {
    /// The default sensors are a BMI088-class MEMS IMU sampled at 1 kHz and
    /// a visual-inertial pose at 50 Hz:
    /// - gyro: noise density 0.014 °/s/√Hz over a 500 Hz band → 5.5e-3 rad/s
    ///   per sample; residual turn-on bias ≈ 0.2–0.3 °/s;
    /// - accelerometer: 175 µg/√Hz over 500 Hz → 0.038 m/s² per sample;
    ///   residual bias ≈ 5 mg;
    /// - pose fix: 1 cm per axis, 0.01 rad (0.6°) per axis.
    ///
    /// `rollo up --ideal-sensors` sets all noise and biases to zero.
    fn default() -> Self {
        Self {
            substeps: 10,
            gyro_noise_std: 5.5e-3,
            gyro_bias: [0.004, -0.003, 0.005],
            accel_noise_std: 0.038,
            accel_bias: [0.05, -0.04, 0.06],
            fix_rate_hz: 50.0,
            fix_position_std: 0.01,
            fix_orientation_std: 0.01,
            seed: 1,
            stale_command_cycles: 20,
            command_wait_us: 0,
        }
    }
}

/// Which filter the estimator process runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EstimatorFilter {
    /// The error-state Kalman filter (gyro and accelerometer biases, rolling
    /// constraint, pose fixes, covariance).
    Eskf,
    /// Gyro dead reckoning on the rolling constraint with scalar blends of
    /// the fixes: the baseline the filter is measured against.
    Complementary,
}

/// Where the estimator takes the terrain's jets from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EstimatorTerrain {
    /// The terrain-map server (prefetched at the predicted next contact
    /// point, Taylor-expanded nearby; exact queries in lockstep).
    Server,
    /// The scenario's terrain, evaluated in-process.
    Local,
}

/// Estimator settings. The `assumed_*` figures are the filter's noise model;
/// their defaults match the plant's default sensors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorConfig {
    /// Identity published in every estimate.
    pub estimator_id: u32,
    /// The filter.
    pub filter: EstimatorFilter,
    /// Where the terrain jets come from.
    pub terrain: EstimatorTerrain,
    /// Gyro white noise assumed, per sample (rad/s).
    pub assumed_gyro_noise_std: f64,
    /// Gyro bias random walk assumed (rad/s/√s).
    pub assumed_gyro_bias_walk: f64,
    /// Accelerometer white noise assumed, per sample (m/s²).
    pub assumed_accel_noise_std: f64,
    /// Accelerometer bias random walk assumed (m/s²/√s).
    pub assumed_accel_bias_walk: f64,
    /// Prior standard deviation of the gyro bias (rad/s).
    pub initial_gyro_bias_std: f64,
    /// Prior standard deviation of the accelerometer bias (m/s²).
    pub initial_accel_bias_std: f64,
    /// Fuse the accelerometer (between pose fixes).
    pub use_accelerometer: bool,
    /// Largest distance from a served jet at which its Taylor expansion is
    /// used (m); farther points are queried and waited for.
    pub max_taylor_distance_m: f64,
    /// How long to wait for a terrain answer in real time (µs).
    pub terrain_deadline_us: u64,
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        Self {
            estimator_id: 1,
            filter: EstimatorFilter::Eskf,
            terrain: EstimatorTerrain::Server,
            assumed_gyro_noise_std: 5.5e-3,
            assumed_gyro_bias_walk: 2e-5,
            assumed_accel_noise_std: 0.038,
            assumed_accel_bias_walk: 1e-4,
            initial_gyro_bias_std: 0.01,
            initial_accel_bias_std: 0.1,
            use_accelerometer: true,
            max_taylor_distance_m: 0.03,
            terrain_deadline_us: 400,
        }
    }
}

/// How the controller obtains the terrain jet.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TerrainQueryMode {
    /// Ask for the jet at the contact point predicted for the next cycle,
    /// after publishing; use the answer's Taylor expansion next cycle. No
    /// wake-up on the critical path.
    Predicted,
    /// Ask for the jet at the estimated contact point inside the cycle and
    /// wait for it (up to the terrain deadline).
    Exact,
}

/// What starts a real-time control cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ControllerTrigger {
    /// The estimate's event: the cycle runs on each estimate as it is
    /// published (sensor-synchronous; fixed-rate at the IMU's rate), with an
    /// absolute deadline `estimate_deadline_us` after the next sample's
    /// expected time as its watchdog (no estimate by then: a hold, counted).
    Estimate,
    /// A timer `phase_us` after the plant's tick, for sensors that are not
    /// periodic: the newest estimate, whatever it is.
    Timer,
}

/// Controller settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerConfig {
    /// What starts a real-time cycle: `estimate` (sensor-synchronous) or
    /// `timer` (at `phase_us`). Lockstep always runs on the estimate.
    pub trigger: ControllerTrigger,
    /// With `trigger = "estimate"`: the watchdog, how long after the next
    /// sample's expected time (the last estimate's sample time + one period)
    /// an estimate may still come before the cycle holds (µs).
    pub estimate_deadline_us: u64,
    /// With `trigger = "timer"`: offset of the controller's cycle after the
    /// plant's tick (µs), set just after the estimate is expected.
    pub phase_us: u64,
    /// Deadline of a terrain answer inside the cycle (µs).
    pub terrain_deadline_us: u64,
    /// Terrain query mode (lockstep always uses `exact`).
    pub terrain_query: TerrainQueryMode,
    /// An estimate older than this many cycles is stale: the controller holds.
    pub stale_estimate_cycles: u64,
    /// Spin this long before each deadline (µs); 0 = pure sleep (production).
    pub spin_margin_us: u64,
    /// Largest distance between the queried and the estimated contact point
    /// for which the answer's Taylor expansion is used (m).
    pub max_taylor_distance_m: f64,
}

impl Default for ControllerConfig {
    fn default() -> Self {
        Self {
            trigger: ControllerTrigger::Estimate,
            estimate_deadline_us: 500,
            phase_us: 250,
            terrain_deadline_us: 300,
            terrain_query: TerrainQueryMode::Predicted,
            stale_estimate_cycles: 20,
            spin_margin_us: 0,
            max_taylor_distance_m: 0.05,
        }
    }
}

/// Allocator settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AllocatorConfig {
    /// A wrench request older than this many cycles is stale: safe output.
    pub stale_wrench_cycles: u64,
}

impl Default for AllocatorConfig {
    fn default() -> Self {
        Self {
            stale_wrench_cycles: 20,
        }
    }
}

/// What the launcher does when a process of the set dies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RestartPolicy {
    /// Restart it (after `restart_delay_ms`, at most `max_restarts` times).
    OnFailure,
    /// Stop the set: the remaining processes are already in their safe
    /// behaviour, the launcher stops them and reports the death.
    Never,
}

/// The launcher's supervision of the set (real time; in lockstep a death
/// ends the run).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SupervisorConfig {
    /// What to do when a process dies.
    pub restart: RestartPolicy,
    /// Wait before restarting (ms).
    pub restart_delay_ms: u64,
    /// Restarts allowed per process and run; one more death stops the set.
    pub max_restarts: u32,
    /// At the set's stop, how long a process may take after SIGTERM before
    /// SIGKILL (ms). The rotors have their safe output before this begins;
    /// what a process does in it is writing its results (the per-10-ms
    /// records are written while the run goes, so this does not grow with
    /// the run's length).
    pub stop_timeout_ms: u64,
}

impl Default for SupervisorConfig {
    fn default() -> Self {
        Self {
            restart: RestartPolicy::OnFailure,
            restart_delay_ms: 20,
            max_restarts: 5,
            stop_timeout_ms: 5_000,
        }
    }
}

/// The recorder (`rollo up --record`, `rollo record`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecorderConfig {
    /// Wall time after which the recording goes on in its next part, a
    /// whole MCAP file `STEM.N.mcap` beside the first (s): the recorder
    /// holds one part's index, however long the run. 0: one file.
    pub split_s: f64,
}

impl Default for RecorderConfig {
    fn default() -> Self {
        // 10 min: about 1.3 GB of a real-time set's traffic.
        Self { split_s: 600.0 }
    }
}

/// The robot's rotor geometry (MODEL.md's hexacopter family).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RotorConfig {
    /// Arm length (m).
    pub arm: f64,
    /// Alternating tilt of the thrust axes about the arms (degrees).
    pub tilt_deg: f64,
    /// Reaction-torque coefficient k (m).
    pub torque_coefficient: f64,
    /// Lower thrust bound (N).
    pub thrust_min: f64,
    /// Upper thrust bound (N).
    pub thrust_max: f64,
}

impl RotorConfig {
    /// The geometry, checked (rank 6, ordered bounds); errors name the keys.
    pub fn geometry(&self) -> Result<rollo_model::allocation::RotorGeometry, super::Invalid> {
        let g = rollo_model::allocation::RotorGeometry::tilted_hexacopter(
            self.arm,
            self.tilt_deg.to_radians(),
            self.torque_coefficient,
            self.thrust_min,
            self.thrust_max,
        );
        g.check()
            .map_err(|e| super::invalid("rotors.*", format!("rotor geometry refused: {e}")))?;
        Ok(g)
    }
}

/// What the terrain-map server serves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TerrainMapSource {
    /// The scenario's analytic terrain.
    Analytic,
    /// A map fitted to a point cloud (`rollo terrain fit`), from `map_file`.
    Map,
}

/// Terrain-map server settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TerrainMapConfig {
    /// What to serve.
    pub source: TerrainMapSource,
    /// The fitted map (`.rmap`, or a tiled `.rtiles`) when `source =
    /// "map"`; relative paths are taken from the working directory of
    /// `rollo up`.
    pub map_file: Option<PathBuf>,
    /// Where the robot's inertial frame has its origin, in the map's
    /// source coordinates [x, y, z] (m; a survey's UTM easting, northing
    /// and height of the start, say); default the map's own local origin
    /// (the inertial frame is the map's local frame). The server answers in
    /// the inertial frame.
    pub inertial_origin: Option<[f64; 3]>,
    /// A tiled map: the tiles kept in memory around the robot's, this many
    /// tiles each way (default 2: a 5 × 5 square).
    pub tile_radius: usize,
}

impl Default for TerrainMapConfig {
    fn default() -> Self {
        Self {
            source: TerrainMapSource::Analytic,
            map_file: None,
            inertial_origin: None,
            tile_radius: 2,
        }
    }
}

/// The gateway (`rollo up --gateway`, `rollo-gateway`): the set's services
/// relayed over Zenoh to other computers, by an allow-list.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GatewayConfig {
    /// Zenoh endpoints to listen on (e.g. `tcp/127.0.0.1:7447`).
    pub listen: Vec<String>,
    /// Zenoh endpoints to connect to (another computer's gateway or router).
    pub connect: Vec<String>,
    /// The robot's name: key expressions are `rollo/{robot}/{topic}`.
    pub robot: String,
    /// Topics relayed out (the allow-list), from: `state/estimate`,
    /// `control/reference`, `actuators/rotors`, `diagnostics`, `truth/state`,
    /// `sensors/position`, `terrain/answers`.
    pub out: Vec<String>,
    /// Most messages per second per relayed topic and publisher, at most
    /// 100 (the gateway looks every 10 ms; the newest is sent, the others
    /// are counted as decimated).
    pub out_rate_hz: f64,
    /// What other computers may send in, from: `sensors/position` (pose
    /// fixes), `control/path` (path commands), `terrain/map` (map files).
    pub inbound: Vec<String>,
    /// Answer terrain jets to other hosts (`rollo/{robot}/terrain/jet`).
    pub terrain_queryable: bool,
    /// Zenoh user/password authentication: a file of `user:password`
    /// lines that peers must present one of (absent: no authentication).
    /// Relative paths are taken from the working directory of `rollo up`.
    pub credentials_file: Option<PathBuf>,
    /// This gateway's own user name, when it connects to a peer that
    /// authenticates.
    pub user: Option<String>,
    /// This gateway's own password (with `user`).
    pub password: Option<String>,
    /// Zenoh multicast scouting (off: peers are found by `listen`/`connect` only).
    pub multicast_scouting: bool,
}

impl Default for GatewayConfig {
    fn default() -> Self {
        Self {
            listen: vec!["tcp/127.0.0.1:7447".into()],
            connect: Vec::new(),
            robot: "rollo".into(),
            out: [
                "state/estimate",
                "control/reference",
                "actuators/rotors",
                "diagnostics",
                "truth/state",
            ]
            .map(String::from)
            .to_vec(),
            out_rate_hz: 50.0,
            inbound: ["sensors/position", "control/path", "terrain/map"]
                .map(String::from)
                .to_vec(),
            terrain_queryable: true,
            credentials_file: None,
            user: None,
            password: None,
            multicast_scouting: false,
        }
    }
}

/// Topics the gateway may relay out.
pub const GATEWAY_OUT: [&str; 7] = [
    "state/estimate",
    "control/reference",
    "actuators/rotors",
    "diagnostics",
    "truth/state",
    "sensors/position",
    "terrain/answers",
];
/// Topics the gateway may relay in. Never: wrench requests, rotor
/// commands, IMU samples.
pub const GATEWAY_IN: [&str; 3] = ["sensors/position", "control/path", "terrain/map"];
