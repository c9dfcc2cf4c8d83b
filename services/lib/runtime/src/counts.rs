//! Each process's counters, one typed struct per process: what it writes
//! into the `counters` of its `<name>.json` ([`ServiceResult::set_counts`])
//! and what the report, the bench and the tests read back
//! ([`ServiceResult::counts`]). A counter is a field, so renaming one is a
//! compile error wherever it is read, not a silent 0.
//!
//! The file keeps one flat map of `u64` by name, as it always had: fields
//! are written under their own names (or a `rename`), `None` is left out,
//! and the per-input or per-topic counters whose names are built at run
//! time (`input.<input>.<reason>`, `out.<topic>.<what>`) sit in each
//! struct's flattened map.
//!
//! [`ServiceResult::set_counts`]: crate::results::ServiceResult::set_counts
//! [`ServiceResult::counts`]: crate::results::ServiceResult::counts

use std::collections::BTreeMap;

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::process::Process;

/// A process's typed counters.
pub trait Counts: Serialize + DeserializeOwned + Default {
    /// The process whose counters these are (its results file is
    /// `<name>.json`).
    const PROCESS: Process;
}

/// Refusals of an input, by input and reason: `input.<input>.<reason>`
/// (counts of messages), as [`rollo_interfaces::validate`]'s inboxes name them.
pub type InputRefusals = BTreeMap<String, u64>;

/// `counts` as the file's flat map: each field under its name, `None` left out.
///
/// # Panics
/// If `C` has a field that is not a `u64`, an `Option<u64>` or a flattened
/// map of them, which the tests of every struct here rule out.
pub fn to_map<C: Serialize>(counts: &C) -> BTreeMap<String, u64> {
    let value = serde_json::to_value(counts).expect("counters serialise");
    let serde_json::Value::Object(map) = value else {
        panic!("counters are a struct: {value}");
    };
    map.into_iter()
        .filter(|(_, v)| !v.is_null())
        .map(|(k, v)| {
            let n = v
                .as_u64()
                .unwrap_or_else(|| panic!("counter `{k}` is not a u64: {v}"));
            (k, n)
        })
        .collect()
}

/// The typed counters of a file's flat map; a counter it lacks is 0 (or
/// `None`).
///
/// # Panics
/// As [`to_map`], for a `C` with a field that is not a count.
pub fn from_map<C: DeserializeOwned>(counters: &BTreeMap<String, u64>) -> C {
    let map: serde_json::Map<String, serde_json::Value> = counters
        .iter()
        .map(|(k, &v)| (k.clone(), v.into()))
        .collect();
    serde_json::from_value(serde_json::Value::Object(map))
        .unwrap_or_else(|e| panic!("counters into {}: {e}", std::any::type_name::<C>()))
}

/// The plant's counters (`plant.json`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PlantCounts {
    /// Integration steps taken (one per period).
    pub steps: u64,
    /// Position fixes published.
    pub fixes_published: u64,
    /// Rotor commands with a non-finite thrust (refused: zero thrust).
    pub rejected_rotor_commands: u64,
    /// Contact checks made (one per step).
    pub contact_checks: u64,
    /// Steps with the shell off the ground (normal force ≤ 0).
    pub contact_lost_samples: u64,
    /// Runs of consecutive lift-off steps.
    pub contact_lost_episodes: u64,
    /// Steps whose contact force left the friction cone.
    pub slip_samples: u64,
    /// Runs of consecutive slipping steps.
    pub slip_episodes: u64,
    /// Ticks stepped without the command answering their sample (late or
    /// missing: the previous command is held).
    pub late_rotor_commands: u64,
    /// Ticks that waited for their command (`plant.command_wait_us`).
    pub ticks_waited_for_command: u64,
    /// Ticks the plant slept through (the machine stalled), stepped late
    /// under the command in force.
    pub stalled_ticks_caught_up: u64,
    /// Ticks on the rotors' failsafe (the command older than the staleness
    /// bound).
    pub failsafe_ticks: u64,
    /// Ticks a restarted plant stepped under the failsafe for the time it
    /// was down, publishing nothing.
    pub resumed_ticks: u64,
    /// The step a restarted plant resumed at (0: not restarted).
    pub resumed_at_step: u64,
    /// Faults injected into its IMU samples and fixes.
    pub faults_injected: u64,
    /// Rows of its run record (`trajectory.csv`, `truth.csv`) dropped because the writer
    /// fell behind the real-time cycle (a lockstep run waits instead).
    pub record_rows_dropped: u64,
    /// Refusals of its inputs (`input.rotors.<reason>`).
    #[serde(flatten)]
    pub inputs: InputRefusals,
}

impl Counts for PlantCounts {
    const PROCESS: Process = Process::Plant;
}

/// The estimator's counters (`estimator.json`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct EstimatorCounts {
    /// Estimates published.
    pub estimates: u64,
    /// IMU samples and fixes refused, all reasons.
    pub rejected_inputs: u64,
    /// Faults injected into its estimates.
    pub faults_injected: u64,
    /// IMU samples taken before the first fix (answered with an invalid
    /// estimate flagged `AWAITING_FIX`).
    pub samples_before_first_fix: u64,
    /// Times the IMU watchdog (three periods after the last sample) fired.
    pub imu_watchdog_fired: u64,
    /// Of those, times a sample was found pending (a wake-up that was lost).
    pub imu_watchdog_found: u64,
    /// Fixes fused with their own sample (same origin time).
    pub own_fixes_fused: u64,
    /// Asynchronous fixes fused with the first sample after them.
    pub async_fixes_fused: u64,
    /// Fixes never fused because a newer one was fused first.
    pub fixes_superseded: u64,
    /// Fixes never fused because no sample came within the async window
    /// after them.
    pub fixes_expired: u64,
    /// Fixes dropped unfused because the queue was full.
    pub fixes_evicted: u64,
    /// Fixes dropped with their own sample, which the filter did not take.
    pub fixes_orphaned: u64,
    /// Asynchronous fixes taken too long before the sample (a remote
    /// source or link lagging).
    pub fixes_too_old: u64,
    /// Filter updates that failed (answered with an invalid estimate).
    pub update_failures: u64,
    /// Invalid estimates published (awaiting a fix, a refused sample, a
    /// failed update), so the chain never waits on one that will not come.
    pub invalid_estimates_published: u64,
    /// The Kalman filter's fused fixes (absent for another filter).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fixes_fused: Option<u64>,
    /// The Kalman filter's fixes refused by its innovation gate.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fixes_rejected: Option<u64>,
    /// The Kalman filter's accelerometer updates fused.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub accel_fused: Option<u64>,
    /// The Kalman filter's accelerometer updates refused by its gate.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub accel_rejected: Option<u64>,
    /// The Kalman filter's re-initialisations on a diverged state.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reinitialisations: Option<u64>,
    /// Terrain jets answered by the client's Taylor prediction (absent
    /// when the terrain is not served).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub terrain_taylor_hits: Option<u64>,
    /// Terrain jets asked of the terrain-map server.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub terrain_exact_queries: Option<u64>,
    /// Rows of its run record (`estimates.csv`) dropped because the writer
    /// fell behind the real-time cycle (a lockstep run waits instead).
    pub record_rows_dropped: u64,
    /// Refusals of its inputs (`input.imu.*`, `input.position.*`,
    /// `input.terrain_answer.*`).
    #[serde(flatten)]
    pub inputs: InputRefusals,
}

impl Counts for EstimatorCounts {
    const PROCESS: Process = Process::Estimator;
}

/// The controller's counters (`controller.json`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ControllerCounts {
    /// Control cycles run.
    pub cycles: u64,
    /// Cycles published after the plant's tick that follows the one they
    /// answer, and cycles that never ran: estimates skipped for a newer
    /// one, ticks the timer skipped (`rollo_control::GateCounts`).
    pub deadline_misses: u64,
    /// Estimates skipped (two for one wake-up: the older), and periods the
    /// fixed-rate clock skipped.
    pub skipped_cycles: u64,
    /// Holds (τ = 0, safe output) for want of any estimate.
    pub holds_no_estimate: u64,
    /// Holds on an estimate older than the staleness bound.
    pub holds_stale_estimate: u64,
    /// Holds on an estimate flagged or found invalid.
    pub holds_invalid_estimate: u64,
    /// Holds for want of a terrain jet.
    pub holds_no_terrain: u64,
    /// Holds where the terrain is too concave for the law (MODEL.md §3).
    pub holds_too_concave: u64,
    /// Holds after the run's last sample, while the set stops (not a
    /// fault: no estimate is due).
    pub holds_run_ended: u64,
    /// Cycles without a fresh terrain jet (the last good answer's
    /// expansion, or none).
    pub terrain_fallbacks: u64,
    /// Terrain jets answered by the client's Taylor prediction.
    pub terrain_predicted_hits: u64,
    /// Terrain jets asked of the terrain-map server.
    pub terrain_exact_queries: u64,
    /// Cycles run on the same estimate as the one before.
    pub repeated_estimates: u64,
    /// Holds because no estimate came by the estimate deadline
    /// (`controller.estimate_deadline_us`), for a sample within the run.
    pub estimate_deadline_holds: u64,
    /// Hand-overs from one estimator to another.
    pub estimator_switches: u64,
    /// Estimates from a second estimator while one held the lock.
    pub conflicting_estimates: u64,
    /// The last hand-over's gap (cycles without an admitted estimate).
    pub last_gap_cycles: u64,
    /// The longest such gap (cycles).
    pub max_gap_cycles: u64,
    /// The longest recovery after a hand-over (cycles).
    pub max_recovery_cycles: u64,
    /// The longest recovery after a hand-over (the estimates' sample periods).
    pub max_recovery_samples: u64,
    /// The estimator holding the lock at the end (0: none).
    pub active_estimator_id: u64,
    /// The control period (ns).
    pub period_ns: u64,
    /// Paths taken from `path_command`.
    pub paths_taken: u64,
    /// Paths refused: for another law than the scenario's.
    pub paths_refused_wrong_law: u64,
    /// Paths refused: starting before the controller's path time.
    pub paths_refused_in_the_past: u64,
    /// Paths superseded by a newer one before they started.
    pub paths_superseded: u64,
    /// Paths refused because the governor owns the reference.
    pub paths_refused_governed: u64,
    /// The path being followed at the end (0: the scenario's own).
    pub active_path_id: u64,
    /// Faults injected into its commands.
    pub faults_injected: u64,
    /// Governor envelope samples the terrain gave no jet for before the
    /// run (σ* = 0 there, the path slowed for them; a map's edge, or a
    /// terrain-map server that did not answer).
    pub governor_envelope_missing_jets: u64,
    /// When the governor's transition ended (µs of sample time; absent
    /// without a governor or before it ends).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub governor_transition_end_us: Option<u64>,
    /// Rows of its run record (`control.csv`) dropped because the writer
    /// fell behind the real-time cycle (a lockstep run waits instead).
    pub record_rows_dropped: u64,
    /// Refusals of its inputs (`input.estimate.*`, `input.rotors.*`,
    /// `input.path_command.*`, `input.waypoint_command.*`,
    /// `input.terrain_answer.*`).
    #[serde(flatten)]
    pub inputs: InputRefusals,
}

impl Counts for ControllerCounts {
    const PROCESS: Process = Process::Controller;
}

/// The allocator's counters (`allocator.json`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct AllocatorCounts {
    /// Rotor commands published.
    pub commands: u64,
    /// 1 once the final safe output went out on the stop.
    pub final_safe_output: u64,
    /// Wrench requests refused, all reasons.
    pub rejected_requests: u64,
    /// Faults injected into its rotor commands.
    pub faults_injected: u64,
    /// Commands published with the safe-output flag.
    pub safe_outputs: u64,
    /// Commands published with the saturated flag (a rotor at its bound).
    pub saturated_commands: u64,
    /// Refusals of its input (`input.wrench.<reason>`).
    #[serde(flatten)]
    pub inputs: InputRefusals,
}

impl Counts for AllocatorCounts {
    const PROCESS: Process = Process::Allocator;
}

/// The terrain-map server's counters (`terrain-map.json`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TerrainMapCounts {
    /// Queries answered.
    pub answers: u64,
    /// Terrain maps loaded while running.
    pub maps_loaded: u64,
    /// Terrain maps refused.
    pub maps_refused: u64,
    /// The generation of the map served at the end.
    pub map_generation: u64,
    /// Queries answered with the invalid-query status.
    pub invalid_queries: u64,
    /// Tiles brought in (absent for an untiled map).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tiles_loaded: Option<u64>,
    /// Of those, locked in memory (the rest read page by page).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tiles_locked: Option<u64>,
    /// Tiles let go.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tiles_released: Option<u64>,
    /// Tiles refused for a non-finite coefficient.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tiles_bad: Option<u64>,
    /// Most tiles kept at once.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tiles_resident_max: Option<u64>,
    /// Refusals of its input (`input.terrain_query.<reason>`).
    #[serde(flatten)]
    pub inputs: InputRefusals,
}

impl Counts for TerrainMapCounts {
    const PROCESS: Process = Process::TerrainMap;
}

/// The recorder's counters (`recorder.json`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RecorderCounts {
    /// Messages written.
    pub messages: u64,
    /// Messages missed (sequence gaps), all topics.
    pub missed: u64,
    /// Messages missed per topic (`<topic with _ for />.missed`).
    #[serde(flatten)]
    pub per_topic: BTreeMap<String, u64>,
}

impl Counts for RecorderCounts {
    const PROCESS: Process = Process::Recorder;
}

/// The Foxglove live view's counters (`foxglove.json`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct FoxgloveCounts {
    /// Messages taken from the set.
    pub received: u64,
    /// Messages sent to a client.
    pub forwarded: u64,
    /// Messages left out by decimation or because no client listened.
    pub decimated: u64,
    /// Messages missed (sequence gaps).
    pub missed: u64,
    /// Scene updates sent.
    pub scene_updates: u64,
    /// Clients that connected.
    pub clients_connected: u64,
    /// Channel subscriptions made by clients.
    pub subscriptions: u64,
    /// Per topic (`<topic with _ for />.forwarded`, `….missed`).
    #[serde(flatten)]
    pub per_topic: BTreeMap<String, u64>,
}

impl Counts for FoxgloveCounts {
    const PROCESS: Process = Process::Foxglove;
}

/// The Zenoh gateway's counters (`gateway.json`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct GatewayCounts {
    /// Wake-ups of the outbound loop (every 10 ms).
    pub looks: u64,
    /// Messages dropped from the outbound queue (the far side too slow).
    pub queue_dropped: u64,
    /// Zenoh puts that failed.
    pub put_errors: u64,
    /// Terrain maps admitted from the far side.
    #[serde(rename = "in.terrain/map.admitted")]
    pub maps_admitted: u64,
    /// Terrain maps refused.
    #[serde(rename = "in.terrain/map.refused")]
    pub maps_refused: u64,
    /// Terrain queries (Zenoh queryables) answered.
    #[serde(rename = "terrain.answered")]
    pub terrain_answered: u64,
    /// Terrain queries that did not decode.
    #[serde(rename = "terrain.undecodable")]
    pub terrain_undecodable: u64,
    /// Terrain queries the terrain-map server did not answer in time.
    #[serde(rename = "terrain.late")]
    pub terrain_late: u64,
    /// Per relayed topic: `out.<topic>.{received,forwarded,decimated,missed}`
    /// and `in.<topic>.{admitted,undecodable,refused.<reason>}`.
    #[serde(flatten)]
    pub per_topic: BTreeMap<String, u64>,
}

impl Counts for GatewayCounts {
    const PROCESS: Process = Process::Gateway;
}

/// The ROS 2 bridge's counters (`ros2.json`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Ros2Counts {
    /// Wake-ups of the bridge's look at its taps (every 10 ms at most).
    pub looks: u64,
    /// ROS time − CLOCK_MONOTONIC, the one offset of every stamp (ns).
    pub ros_time_offset_ns: u64,
    /// Per topic: `out.<name>.{written,matched}`, `out.raw.<name>.*`,
    /// `tap.<topic>.{received,missed}` and
    /// `in.{fix,path}.{admitted,undecodable,big_endian,matched,<reason>}`.
    #[serde(flatten)]
    pub per_topic: BTreeMap<String, u64>,
}

impl Counts for Ros2Counts {
    const PROCESS: Process = Process::Ros2;
}

/// The PX4 driver's counters (`px4.json`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Px4Counts {
    /// `sensor_combined` samples handed to the set as IMU samples.
    pub imu_samples: u64,
    /// `vehicle_odometry` samples handed to the set as fixes.
    pub fixes: u64,
    /// `actuator_motors` written.
    pub rotor_commands: u64,
    /// `offboard_control_mode` heartbeats written.
    pub heartbeats: u64,
    /// Times the outputs went to disarmed (NaN).
    pub disarms: u64,
    /// Operator requests (arm, offboard, disarm) sent to PX4.
    pub operator_requests: u64,
    /// Times the map of PX4's clock started again (PX4 rebooted, a
    /// time-sync step).
    pub clock_resets: u64,
    /// DDS samples refused: not the message's layout (or not XCDR1 LE).
    pub refused_malformed: u64,
    /// Refused: NaN or infinite where the message needs a number.
    pub refused_non_finite: u64,
    /// Refused: beyond the deployment's limits, or an unknown frame.
    pub refused_out_of_range: u64,
    /// Refused: older at arrival than the deployment allows.
    pub refused_stale: u64,
    /// Refused: not after the previous sample of its topic.
    pub refused_out_of_order: u64,
    /// Refused: PX4's odometry reset counter moved (a jump of its estimate).
    pub refused_resets: u64,
    /// Refused: PX4's clock not known yet (its first samples teach it).
    pub refused_clock_unknown: u64,
    /// Refused: sampled before the run's start.
    pub refused_before_run: u64,
}

impl Counts for Px4Counts {
    const PROCESS: Process = Process::Px4;
}

#[cfg(test)]
#[path = "counts_tests.rs"]
mod tests;
