//! The wire contract of the rollo process set: messages, their common
//! header, and service names.
//!
//! Every message is plain data: `#[repr(C)]`, `Copy`, fixed-size arrays of
//! `f64`/`u64`/`u32`, [`ZeroCopySend`] with an explicit versioned type name,
//! so a binary built against another layout cannot connect. Every field's doc
//! gives its unit and frame. Frames: *inertial* is z up, gravity along −z;
//! *body* is fixed to the robot; quaternions are `[w, x, y, z]`, body to
//! inertial. Times are `CLOCK_MONOTONIC` nanoseconds unless named `_s`.
//!
//! Service names are `"{prefix}/{topic}"` ([`service_name`]); the prefix is
//! also the iceoryx2 domain, so two sets under different prefixes never meet.
//!
//! ```
//! use rollo_interfaces::{Header, ImuSample, service_name, topics};
//! let imu = ImuSample { header: Header::new(7, 100, 90), ..ImuSample::default() };
//! assert_eq!(imu.header.seq, 7);
//! assert_eq!(service_name("rollo", topics::IMU), "rollo/sensors/imu");
//! ```

use iceoryx2::prelude::ZeroCopySend;

pub mod px4;
pub mod ros_msgs;
pub mod schema;
pub mod topic_types;
pub mod validate;
pub mod waypoints;

pub use px4::{Px4Request, Px4Status};
pub use waypoints::WaypointCommand;

message! {
    /// The header every message starts with.
    #[type_name("rollo.Header.v1")]
    pub struct Header {
        /// Publisher's sequence number, +1 per message (count).
        pub seq: u64,
        /// When this message was published (ns, CLOCK_MONOTONIC).
        pub publish_ns: u64,
        /// When the sensor sample this message derives from was taken (ns,
        /// CLOCK_MONOTONIC); travels unchanged from the IMU sample to the rotor
        /// command, so end-to-end latency is measurable at the end of the chain.
        pub origin_ns: u64,
    }
}

impl Header {
    /// A header.
    pub fn new(seq: u64, publish_ns: u64, origin_ns: u64) -> Self {
        Self {
            seq,
            publish_ns,
            origin_ns,
        }
    }
}

/// The topics of the set (the part of a service name after the prefix).
pub mod topics {
    /// [`crate::ImuSample`], 1 kHz, plant or IMU driver → estimator.
    pub const IMU: &str = "sensors/imu";
    /// [`crate::PositionFix`], 50 Hz by default, plant or positioning driver → estimator.
    pub const POSITION: &str = "sensors/position";
    /// [`crate::TrueState`], simulation only, plant → observers.
    pub const TRUTH: &str = "truth/state";
    /// [`crate::StateEstimate`], 1 kHz, estimator → controller, allocator.
    pub const ESTIMATE: &str = "state/estimate";
    /// [`crate::ControlReference`], 1 kHz, the reference the controller tracks.
    pub const REFERENCE: &str = "control/reference";
    /// [`crate::WrenchRequest`], 1 kHz, controller → allocator.
    pub const WRENCH: &str = "control/wrench";
    /// [`crate::RotorCommand`], 1 kHz, allocator → plant or rotor driver.
    pub const ROTORS: &str = "actuators/rotors";
    /// Request–response [`crate::TerrainQuery`] → [`crate::TerrainAnswer`], controller ↔ terrain-map.
    pub const TERRAIN_JET: &str = "terrain/jet";
    /// Event: a terrain query was sent (wakes the terrain-map server).
    pub const TERRAIN_REQUEST_EVENT: &str = "terrain/jet/request";
    /// Event: a terrain answer was sent (wakes a waiting controller).
    pub const TERRAIN_ANSWER_EVENT: &str = "terrain/jet/answer";
    /// [`crate::TerrainAnswer`]s as the terrain-map server sends them (for
    /// recordings: request–response traffic is not observable otherwise).
    pub const TERRAIN_ANSWERS: &str = "terrain/answers";
    /// [`crate::Diagnostics`], 10 Hz, every process.
    pub const DIAGNOSTICS: &str = "diagnostics";
    /// [`crate::PathCommand`], on demand, ground station (through the
    /// gateway) → controller.
    pub const PATH_COMMAND: &str = "control/path";
    /// [`crate::MapUpdate`], on demand, gateway → terrain-map server: a new
    /// fitted map to serve.
    pub const MAP_UPDATE: &str = "terrain/map";
}

/// The full service name of `topic` under `prefix`.
pub fn service_name(prefix: &str, topic: &str) -> String {
    format!("{prefix}/{topic}")
}

message! {
    /// An IMU sample: gyro and accelerometer, body frame.
    #[type_name("rollo.ImuSample.v1")]
    pub struct ImuSample {
        /// Common header; `origin_ns` is the sample time.
        pub header: Header,
        /// Scenario time of the sample (s): the plant's simulated clock, or the
        /// driver's time since the set started.
        pub sample_time_s: f64,
        /// Angular velocity (rad/s, body frame), with the configured bias and noise.
        pub gyro: [f64; 3],
        /// Specific force a − g (m/s², body frame), with the configured bias and noise.
        pub accel: [f64; 3],
    }
}

message! {
    /// A pose fix of the sphere's centre from an external positioning system
    /// (motion capture, or the plant in simulation).
    #[type_name("rollo.PositionFix.v1")]
    pub struct PositionFix {
        /// Common header; `origin_ns` is the fix time.
        pub header: Header,
        /// Scenario time of the fix (s).
        pub sample_time_s: f64,
        /// Centre of the sphere r_P (m, inertial).
        pub position: [f64; 3],
        /// Orientation [w, x, y, z], body to inertial; valid when `has_orientation` is 1.
        pub orientation: [f64; 4],
        /// Standard deviation of each position component (m).
        pub position_std_m: f64,
        /// Standard deviation of the orientation, per axis (rad).
        pub orientation_std_rad: f64,
        /// 1 when `orientation` is valid, 0 when the fix is position only.
        pub has_orientation: u32,
        /// Padding (zero).
        pub reserved: u32,
    }
}

message! {
    /// The plant's true state (simulation only).
    #[type_name("rollo.TrueState.v1")]
    pub struct TrueState {
        /// Common header.
        pub header: Header,
        /// Scenario time (s).
        pub sample_time_s: f64,
        /// Plant step index (count).
        pub step: u64,
        /// Contact point r_C (m, inertial).
        pub contact: [f64; 3],
        /// Centre r_P (m, inertial).
        pub centre: [f64; 3],
        /// Orientation [w, x, y, z], body to inertial.
        pub orientation: [f64; 4],
        /// Angular velocity ω (rad/s, inertial).
        pub omega: [f64; 3],
        /// Contact-point velocity [ẋ_C, ẏ_C] (m/s, inertial).
        pub contact_velocity: [f64; 2],
        /// Spin about the normal ψ (rad).
        pub psi: f64,
        /// Normal contact force λ·n (N).
        pub normal_force: f64,
        /// Tangential contact force |λ_t| (N).
        pub tangential_force: f64,
        /// 1 on the plant's last sample of a lockstep run, else 0.
        pub done: u32,
        /// Padding (zero).
        pub reserved: u32,
    }
}

/// Validity flags of a [`StateEstimate`].
pub mod estimate_flags {
    /// Position (contact, centre) valid.
    pub const POSITION_VALID: u32 = 1;
    /// Orientation valid.
    pub const ORIENTATION_VALID: u32 = 2;
    /// Angular velocity valid.
    pub const OMEGA_VALID: u32 = 4;
    /// All of the above.
    pub const ALL_VALID: u32 = POSITION_VALID | ORIENTATION_VALID | OMEGA_VALID;
    /// Why an estimate is invalid: its IMU sample was refused by the
    /// contract's checks (the estimate repeats the last good state).
    pub const SAMPLE_REFUSED: u32 = 8;
    /// Why: the filter failed on the sample (e.g. the terrain gave no jet).
    pub const FILTER_FAILED: u32 = 16;
    /// Why: the filter waits for its first position fix.
    pub const AWAITING_FIX: u32 = 32;
    /// The reasons an estimator may give with an invalid estimate.
    pub const REASONS: u32 = SAMPLE_REFUSED | FILTER_FAILED | AWAITING_FIX;
}

message! {
    /// The estimator's state estimate: the contract between any estimator and the
    /// controller.
    ///
    /// **The contract.** Any program in any language iceoryx2 binds can be the
    /// estimator: it publishes this message (type name `rollo.StateEstimate.v2`)
    /// on `{prefix}/state/estimate` (a pub-sub service with history 1, buffer 16,
    /// up to 4 publishers, 8 subscribers, 16 nodes, safe overflow) and, after
    /// each sample, notifies the event service of the same name. It reads
    /// `{prefix}/sensors/imu` (woken by that service's event) and
    /// `{prefix}/sensors/position`, and may ask `{prefix}/terrain/jet` for the
    /// terrain's jets (rollo's own filter does; the Python example evaluates the
    /// terrain itself). `estimators/python/rollo_estimator.py` is a complete
    /// example.
    ///
    /// - **Rate and latency**: one estimate per IMU sample (the control rate,
    ///   1 kHz by default), published before the controller's phase (250 µs after
    ///   the sample by default); `header.origin_ns` copies the IMU sample's.
    /// - **Validity**: `flags` must have [`estimate_flags::ALL_VALID`]; values
    ///   must be finite and `orientation` of unit norm (within 1e-6).
    /// - **Staleness**, counted in cycles: an estimate older than
    ///   `controller.stale_estimate_cycles` (20 by default: 20 ms at 1 kHz, where
    ///   PX4 waits 1 s = 1000 cycles) is stale. A stale, invalid or missing
    ///   estimate makes the controller **hold**: it publishes a wrench request
    ///   with τ = 0 and flag `HOLD` (the allocator then gives the safe output),
    ///   counts why, and resumes on the first good estimate (one cycle).
    /// - **Identity**: `estimator_id` names the estimator. The controller
    ///   listens to one estimator at a time; another's estimates are rejected and
    ///   counted (`conflicting_estimates`) while the current one is fresh; once it
    ///   has been silent for the staleness bound and another has published that
    ///   many estimates in a row, the other takes over (a hot swap; the gap is
    ///   reported in cycles as `last_gap_cycles`; control resumes on the new
    ///   one's `stale_estimate_cycles`-th estimate, reported as
    ///   `max_recovery_samples` sample periods after its first — that bound
    ///   − 1 when it answers every sample — and `max_recovery_cycles`).
    #[type_name("rollo.StateEstimate.v2")]
    pub struct StateEstimate {
        /// Common header; `origin_ns` is the IMU sample's.
        pub header: Header,
        /// Scenario time the estimate is valid at (s).
        pub sample_time_s: f64,
        /// Contact point r_C (m, inertial).
        pub contact: [f64; 3],
        /// Centre r_P (m, inertial).
        pub centre: [f64; 3],
        /// Orientation [w, x, y, z], body to inertial (unit norm).
        pub orientation: [f64; 4],
        /// Angular velocity ω (rad/s, inertial).
        pub omega: [f64; 3],
        /// Contact-point velocity [ẋ_C, ẏ_C] (m/s, inertial).
        pub contact_velocity: [f64; 2],
        /// Spin about the normal ψ (rad).
        pub psi: f64,
        /// Variance of the contact point x, y (m²) and of ψ (rad²).
        pub position_variance: [f64; 3],
        /// Variance of the orientation error about inertial x, y, z (rad²).
        pub orientation_variance: [f64; 3],
        /// Variance of ω per inertial axis ((rad/s)²).
        pub omega_variance: [f64; 3],
        /// Full covariance of [x_C (m), y_C (m), θ_x, θ_y, θ_z (rad)], row-major
        /// 5×5: the contact point and the orientation error about the inertial
        /// axes (q_true = Exp(θ) ⊗ q). An estimator without cross terms puts its
        /// variances on the diagonal; all zero means not given.
        pub covariance: [f64; 25],
        /// Estimated gyro bias (rad/s, body); zero if the estimator has none.
        pub gyro_bias: [f64; 3],
        /// Estimated accelerometer bias (m/s², body); zero if none.
        pub accel_bias: [f64; 3],
        /// [`estimate_flags`] bits: `ALL_VALID` for an estimate to act on; an
        /// invalid one (a sample the estimator could not use) clears them and
        /// sets its reason (`REASONS`), so every sample is answered.
        pub flags: u32,
        /// Identity of the estimator that published this (chosen by the estimator).
        pub estimator_id: u32,
    }
}

message! {
    /// A terrain jet query: the jet at a point.
    #[type_name("rollo.TerrainQuery.v1")]
    pub struct TerrainQuery {
        /// Common header.
        pub header: Header,
        /// Query x (m, inertial).
        pub x: f64,
        /// Query y (m, inertial).
        pub y: f64,
        /// Sphere radius for the concavity check (m).
        pub radius: f64,
    }
}

/// Status codes of a [`TerrainAnswer`].
pub mod terrain_status {
    /// The jet is valid.
    pub const OK: u32 = 0;
    /// The point lies outside the map.
    pub const OUTSIDE_MAP: u32 = 1;
    /// The terrain is too concave for the sphere there (jet still given).
    pub const TOO_CONCAVE: u32 = 2;
    /// The query was not valid (non-finite).
    pub const INVALID_QUERY: u32 = 3;
    /// A measured map has too few points there: no data (jet zero).
    pub const NO_DATA: u32 = 4;
}

message! {
    /// The answer to a [`TerrainQuery`].
    #[type_name("rollo.TerrainAnswer.v2")]
    pub struct TerrainAnswer {
        /// Common header; `origin_ns` copies the query's.
        pub header: Header,
        /// The query's sequence number (count).
        pub query_sequence: u64,
        /// Query x (m, inertial).
        pub x: f64,
        /// Query y (m, inertial).
        pub y: f64,
        /// The jet: h (m), h_x, h_y, h_xx, h_xy, h_yy (1/m), h_xxx, h_xxy, h_xyy, h_yyy (1/m²).
        pub jet: [f64; 10],
        /// Uncertainty of h (m, one standard deviation; 0 for analytic terrains).
        pub height_std_m: f64,
        /// Largest principal curvature at the point (1/m, positive concave up).
        pub max_curvature: f64,
        /// [`terrain_status`] code.
        pub status: u32,
        /// Padding (zero).
        pub reserved: u32,
        /// The frame of x, y and the jet: where the robot's inertial frame
        /// has its origin in the served map's source coordinates [x, y, z]
        /// (m; a survey's UTM easting, northing, height). 0 for an analytic
        /// terrain, and for a map fitted in the inertial frame itself.
        pub frame_origin: [f64; 3],
    }
}

message! {
    /// The reference the controller tracks at one cycle.
    #[type_name("rollo.ControlReference.v1")]
    pub struct ControlReference {
        /// Common header.
        pub header: Header,
        /// Scenario time (s).
        pub sample_time_s: f64,
        /// 0: angular velocity (value = ω_d in rad/s, rate = ω̇_d in rad/s²,
        /// inertial); 1: contact point (value = θ_d = [x, y, ψ] in m, m, rad;
        /// rate = θ̇_d; acceleration = θ̈_d).
        pub mode: u32,
        /// Padding (zero).
        pub reserved: u32,
        /// ω_d or θ_d.
        pub value: [f64; 3],
        /// ω̇_d or θ̇_d.
        pub rate: [f64; 3],
        /// 0 or θ̈_d.
        pub acceleration: [f64; 3],
    }
}

/// Coordinates of a [`WrenchRequest`].
pub mod coordinates {
    /// τ = Bᵀ g_p, ω coordinates (N·m).
    pub const ANGULAR_VELOCITY: u32 = 0;
    /// τ = B_tᵀ g_p, θ_t = [x_C, y_C, ψ] coordinates (N, N, N·m).
    pub const CONTACT_POINT: u32 = 1;
}

/// Flags of a [`WrenchRequest`].
pub mod wrench_flags {
    /// The controller holds: no valid estimate or terrain; τ is zero.
    pub const HOLD: u32 = 1;
    /// The terrain jet came from the Taylor fallback this cycle.
    pub const TERRAIN_FALLBACK: u32 = 2;
}

message! {
    /// The controller's request: the generalized force τ = Gᵀ g_p with Gᵀ.
    #[type_name("rollo.WrenchRequest.v2")]
    pub struct WrenchRequest {
        /// Common header; `origin_ns` is the estimate's.
        pub header: Header,
        /// Scenario time of the estimate used (s).
        pub sample_time_s: f64,
        /// The estimate's sequence number (count).
        pub estimate_sequence: u64,
        /// [`coordinates`] code.
        pub coordinates: u32,
        /// [`wrench_flags`] bits.
        pub flags: u32,
        /// τ (N·m for ω coordinates; N, N, N·m for θ_t).
        pub generalized_force: [f64; 3],
        /// Gᵀ, row-major 3×6 (G = B or B_t): any g_p = [f; m] (N, N·m about the
        /// centre, inertial) with Gᵀ g_p = τ gives the requested motion.
        pub g_transpose: [[f64; 6]; 3],
        /// The orientation the controller used [w, x, y, z], body to inertial.
        pub orientation: [f64; 4],
        /// Tracking error: ω_d − ω (rad/s) or θ_d − θ_t (m, m, rad).
        pub error: [f64; 3],
        /// The contact force the requested motion implies without rotors,
        /// λ₀ = m r̈_P − w − f_d (N, inertial); the rotors' force f_p makes it λ₀ − f_p.
        pub contact_force_without_rotors: [f64; 3],
        /// Unit normal of the terrain at the contact (inertial).
        pub contact_normal: [f64; 3],
        /// C = ∂λ/∂τ, row-major 3×3 (N per unit of τ): the contact force of
        /// λ₀ + C (τ_produced − τ) − f_p when τ is not fully produced (all
        /// zero: unknown, λ taken as if τ were).
        pub contact_force_per_generalized_force: [[f64; 3]; 3],
    }
}

/// Flags of a [`RotorCommand`].
pub mod rotor_flags {
    /// The safe output: the wrench request was stale or invalid.
    pub const SAFE_OUTPUT: u32 = 1;
    /// The request was not fully allocated (see `unallocated`).
    pub const SATURATED: u32 = 2;
    /// The predicted normal force is below the configured margin.
    pub const NORMAL_FORCE_LOW: u32 = 4;
    /// The predicted tangential force leaves the friction cone (slip risk).
    pub const SLIP_RISK: u32 = 8;
    /// The allocator stopped at its iteration cap.
    pub const ITERATION_CAP: u32 = 16;
}

message! {
    /// Rotor thrust commands (the driver contract of the actuators).
    #[type_name("rollo.RotorCommand.v1")]
    pub struct RotorCommand {
        /// Common header; `origin_ns` is the wrench request's.
        pub header: Header,
        /// Scenario time of the estimate behind it (s).
        pub sample_time_s: f64,
        /// The wrench request's sequence number (count).
        pub wrench_sequence: u64,
        /// Thrust of each rotor (N, along its axis).
        pub thrust: [f64; 6],
        /// τ − Gᵀ A f, the part of the request not produced (same units as τ).
        pub unallocated: [f64; 3],
        /// Predicted normal contact force λ·n with these thrusts (N; NaN if unknown).
        pub predicted_normal_force: f64,
        /// Predicted tangential contact force |λ_t| (N; NaN if unknown).
        pub predicted_tangential_force: f64,
        /// [`rotor_flags`] bits.
        pub flags: u32,
        /// Bit i set: rotor i at its lower thrust bound.
        pub at_lower: u32,
        /// Bit i set: rotor i at its upper thrust bound.
        pub at_upper: u32,
        /// Allocator iterations used (count).
        pub iterations: u32,
    }
}

message! {
    /// Per-process health and counters, 10 Hz.
    #[type_name("rollo.Diagnostics.v1")]
    pub struct Diagnostics {
        /// Common header.
        pub header: Header,
        /// Process name, UTF-8, zero padded.
        pub process: [u8; 16],
        /// Cycles or messages handled (count).
        pub handled: u64,
        /// Inputs rejected as non-finite, out of range or malformed (count).
        pub rejected: u64,
        /// Inputs rejected as stale or out of sequence (count).
        pub stale: u64,
        /// Deadline misses (count).
        pub deadline_misses: u64,
        /// Fallbacks taken (terrain Taylor fallback, safe output) (count).
        pub fallbacks: u64,
        /// Latency percentiles p50, p99, p99.9, p99.99, max of the process's main
        /// histogram (µs): cycle time for the controller, end-to-end for the allocator.
        pub latency_us: [f64; 5],
    }
}

/// Kinds of a [`PathCommand`] and the meaning of its `parameters`.
pub mod path_kind {
    /// Trajectory law: x = cx + r cos(ν s + φ), y = cy + r sin(ν s + φ),
    /// ψ = 0, s the path's own time; parameters `[cx (m), cy (m), r (m),
    /// ν (rad/s), φ (rad), 0]`.
    pub const CIRCLE: u32 = 1;
    /// Trajectory law: a lemniscate x = cx + a sin ν s, y = cy + (b/2) sin 2ν s;
    /// parameters `[cx (m), cy (m), a (m), b (m), ν (rad/s), 0]`.
    pub const FIGURE_EIGHT: u32 = 2;
    /// Angular-velocity law: a constant ω_d; parameters `[ω_x, ω_y, ω_z
    /// (rad/s, inertial), 0, 0, 0]`.
    pub const CONSTANT_ANGULAR_VELOCITY: u32 = 3;
}

message! {
    /// A new path for the controller (from a ground station, through the
    /// gateway): taken at the first control cycle whose sample time is at or
    /// after `start_time_s`, where the path's own time starts (s = t −
    /// `start_time_s`). The controller keeps its gains and law; a kind the
    /// law cannot follow is refused and counted.
    #[type_name("rollo.PathCommand.v1")]
    pub struct PathCommand {
        /// Common header.
        pub header: Header,
        /// Scenario time at which the path starts (s).
        pub start_time_s: f64,
        /// [`path_kind`] code.
        pub kind: u32,
        /// The sender's number for this command (count), echoed in the
        /// controller's report.
        pub command_id: u32,
        /// The kind's parameters ([`path_kind`]); unused ones zero.
        pub parameters: [f64; 6],
    }
}

message! {
    /// A fitted map (`.rmap`) to serve from now on: written by the gateway
    /// as `{run folder}/maps/map-{generation}.rmap` ([`map_file_name`]),
    /// loaded by the terrain-map server off its answer path and swapped in
    /// between two answers.
    #[type_name("rollo.MapUpdate.v1")]
    pub struct MapUpdate {
        /// Common header.
        pub header: Header,
        /// The map's number, +1 per map sent (count).
        pub generation: u64,
        /// FNV-1a 64 of the file's bytes ([`fnv1a64`]), checked after reading it.
        pub checksum: u64,
        /// The file's size (bytes).
        pub size_bytes: u64,
    }
}

/// The file name of map `generation` in the run folder's `maps/`.
pub fn map_file_name(generation: u64) -> String {
    format!("map-{generation}.rmap")
}

/// FNV-1a 64 of `bytes`: the checksum of a [`MapUpdate`].
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// Writes `name` into a zero-padded 16-byte field (truncated).
pub fn process_name(name: &str) -> [u8; 16] {
    let mut out = [0u8; 16];
    for (o, b) in out.iter_mut().zip(name.bytes()) {
        *o = b;
    }
    out
}
