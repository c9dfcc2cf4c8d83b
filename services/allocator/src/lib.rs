//! The allocator process: rotor thrusts for the controller's generalized
//! force, on MODEL.md's hexacopter (geometry checked at start).
//!
//! Woken by the wrench event, it takes the newest valid [`WrenchRequest`]
//! and publishes the minimum-norm thrusts f with Gᵀ A(q) f = τ (ideal
//! actuators; bounded allocation comes with its own issue), stamping the
//! end-to-end latency (now − the IMU sample's origin stamp) into its
//! histogram. A request that is non-finite, out of sequence or malformed is
//! rejected and counted; a `HOLD` request, or none for `stale_wrench_cycles`,
//! gives the **safe output**: every rotor at its lower bound.

use std::time::Duration;

use anyhow::{Context, Result, anyhow};
use nalgebra::{Matrix6x3, Quaternion, UnitQuaternion, Vector3, Vector6};
use rollo_interfaces::{
    Diagnostics, Header, RotorCommand, WrenchRequest, coordinates, process_name, rotor_flags,
    topics, wrench_flags,
};
use rollo_model::allocation::RotorGeometry;
use rollo_runtime::clock::now_ns;
use rollo_runtime::config::RunConfig;
use rollo_runtime::histogram::Latency;
use rollo_runtime::ipc::{SetNode, wait_event};
use rollo_runtime::lifecycle::{ready_and_wait_for_start, terminating};
use rollo_runtime::results::ServiceResult;
use rollo_runtime::validate;

/// Why a request was rejected, or `None` if it is usable.
pub fn check(w: &WrenchRequest) -> Option<&'static str> {
    if !validate::finite(&w.generalized_force) {
        return Some("non-finite generalized force");
    }
    if !w.g_transpose.iter().all(|r| validate::finite(r)) {
        return Some("non-finite Gᵀ");
    }
    if w.coordinates != coordinates::ANGULAR_VELOCITY && w.coordinates != coordinates::CONTACT_POINT
    {
        return Some("unknown coordinates");
    }
    if w.flags & wrench_flags::HOLD == 0 && !validate::unit_quaternion(&w.orientation) {
        return Some("orientation not a unit quaternion");
    }
    None
}

/// The thrusts (N) for request `w` on `rotors` (pure): the safe output for a
/// hold, the minimum-norm allocation otherwise. Returns thrusts, unallocated
/// τ and flags.
pub fn allocate(rotors: &RotorGeometry, w: &WrenchRequest) -> (Vector6<f64>, Vector3<f64>, u32) {
    let safe = Vector6::repeat(rotors.thrust_min);
    if w.flags & wrench_flags::HOLD != 0 {
        return (safe, Vector3::zeros(), rotor_flags::SAFE_OUTPUT);
    }
    let g = Matrix6x3::from_fn(|i, j| w.g_transpose[j][i]);
    let q = UnitQuaternion::new_normalize(Quaternion::new(
        w.orientation[0],
        w.orientation[1],
        w.orientation[2],
        w.orientation[3],
    ));
    let tau = Vector3::from(w.generalized_force);
    match rotors.allocate_ideal(&g, &q, &tau) {
        Some(f) => {
            let residual = tau - g.transpose() * rotors.wrench(&q, &f);
            (f, residual, 0)
        }
        None => (safe, tau, rotor_flags::SAFE_OUTPUT | rotor_flags::SATURATED),
    }
}

/// Runs the allocator until termination.
pub fn run(cfg: &RunConfig) -> Result<()> {
    let started = now_ns();
    let scenario = cfg.scenario.build(&cfg.scenario_name)?;
    let rotors = scenario.rotors;
    rotors
        .check()
        .map_err(|e| anyhow!("rotor geometry refused: {e}"))?;
    let realtime = rollo_runtime::rt::apply(&cfg.deployment.plan("allocator"));
    let node = SetNode::new(&cfg.prefix, "allocator")?;
    let wrench_sub = node.subscriber::<WrenchRequest>(topics::WRENCH)?;
    let wrench_listener = node.listener(topics::WRENCH)?;
    let rotor_pub = node.publisher::<RotorCommand>(topics::ROTORS)?;
    let rotor_notify = node.notifier(topics::ROTORS)?;
    let diag_pub = node.publisher::<Diagnostics>(topics::DIAGNOSTICS)?;
    let stale =
        Duration::from_nanos(cfg.deployment.allocator.stale_wrench_cycles * cfg.period_ns());
    let _epoch = ready_and_wait_for_start("allocator")?;
    let mut seq = 0u64;
    let mut last_wrench_seq = 0u64;
    let (mut rejected, mut out_of_sequence, mut safe_outputs, mut commands) =
        (0u64, 0u64, 0u64, 0u64);
    let mut end_to_end = Latency::new();
    let mut compute = Latency::new();
    let mut last_request_ns = 0u64;
    let mut safe_since_stale = false;
    while !terminating() {
        let timeout = if cfg.lockstep {
            Duration::from_millis(100)
        } else {
            stale
        };
        wait_event(&wrench_listener, timeout);
        let mut newest = None;
        while let Some(s) = wrench_sub.receive().context("receiving wrench request")? {
            let w = *s;
            if w.header.sequence <= last_wrench_seq {
                out_of_sequence += 1;
                continue;
            }
            last_wrench_seq = w.header.sequence;
            match check(&w) {
                None => newest = Some(w),
                Some(_) => rejected += 1,
            }
        }
        let now = now_ns();
        let (thrust, unallocated, flags, header_origin, sample_time, wseq) = match newest {
            Some(w) => {
                last_request_ns = now;
                safe_since_stale = false;
                let t0 = now_ns();
                let (f, r, flags) = allocate(&rotors, &w);
                compute.record_ns(now_ns() - t0);
                (
                    f,
                    r,
                    flags,
                    w.header.origin_ns,
                    w.sample_time_s,
                    w.header.sequence,
                )
            }
            None => {
                // Stale: once per staleness interval, the safe output (real time only).
                let stale_now = !cfg.lockstep
                    && last_request_ns > 0
                    && now.saturating_sub(last_request_ns) >= stale.as_nanos() as u64;
                if !stale_now || safe_since_stale {
                    continue;
                }
                safe_since_stale = true;
                (
                    Vector6::repeat(rotors.thrust_min),
                    Vector3::zeros(),
                    rotor_flags::SAFE_OUTPUT,
                    now,
                    0.0,
                    0,
                )
            }
        };
        if flags & rotor_flags::SAFE_OUTPUT != 0 {
            safe_outputs += 1;
        }
        seq += 1;
        let publish = now_ns();
        rotor_pub
            .send_copy(RotorCommand {
                header: Header::new(seq, publish, header_origin),
                sample_time_s: sample_time,
                wrench_sequence: wseq,
                thrust: thrust.into(),
                unallocated: unallocated.into(),
                flags,
                reserved: 0,
            })
            .context("publishing rotor command")?;
        rotor_notify.notify().context("notifying rotor command")?;
        commands += 1;
        if wseq != 0 {
            end_to_end.record_ns(now_ns().saturating_sub(header_origin));
        }
        if commands.is_multiple_of(100) {
            let s = end_to_end.summary();
            diag_pub
                .send_copy(Diagnostics {
                    header: Header::new(commands, now_ns(), 0),
                    process: process_name("allocator"),
                    handled: commands,
                    rejected,
                    stale: out_of_sequence,
                    deadline_misses: 0,
                    fallbacks: safe_outputs,
                    latency_us: [s.p50_us, s.p99_us, s.p999_us, s.p9999_us, s.max_us],
                })
                .context("publishing diagnostics")?;
        }
    }
    let mut r = ServiceResult::new("allocator", realtime);
    r.count("commands", commands);
    r.count("rejected_requests", rejected);
    r.count("out_of_sequence_requests", out_of_sequence);
    r.count("safe_outputs", safe_outputs);
    r.histogram("end_to_end", &end_to_end);
    r.histogram("allocation_compute", &compute);
    r.write(&cfg.out_dir, started)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rollo_model::geometry::ContactGeometry;
    use rollo_model::terrain::{AnalyticTerrain, Terrain};

    fn request(tau: [f64; 3]) -> WrenchRequest {
        let jet = AnalyticTerrain::paper_bowl().jet(3.0, 6.0).unwrap();
        let g = ContactGeometry::new(3.0, 6.0, &jet, 0.25, 0.05)
            .unwrap()
            .b_t();
        let gt = g.transpose();
        WrenchRequest {
            coordinates: coordinates::CONTACT_POINT,
            generalized_force: tau,
            g_transpose: [0, 1, 2].map(|i| [0, 1, 2, 3, 4, 5].map(|j| gt[(i, j)])),
            orientation: [1.0, 0.0, 0.0, 0.0],
            ..WrenchRequest::default()
        }
    }

    #[test]
    fn the_allocation_produces_the_requested_generalized_force() {
        let rotors = RotorGeometry::hexacopter_default();
        let w = request([3.0, -2.0, 0.4]);
        assert_eq!(check(&w), None);
        let (f, residual, flags) = allocate(&rotors, &w);
        assert_eq!(flags, 0);
        assert!(residual.norm() < 1e-12, "residual {residual}");
        assert!(f.iter().all(|v| v.is_finite()));
    }

    #[test]
    fn bad_requests_are_rejected_and_a_hold_gives_the_safe_output() {
        let rotors = RotorGeometry::hexacopter_default();
        let mut w = request([1.0, 0.0, 0.0]);
        w.generalized_force[1] = f64::NAN;
        assert!(check(&w).is_some());
        let mut w = request([1.0, 0.0, 0.0]);
        w.g_transpose[2][4] = f64::INFINITY;
        assert!(check(&w).is_some());
        let mut w = request([1.0, 0.0, 0.0]);
        w.orientation = [0.9, 0.0, 0.0, 0.0];
        assert!(check(&w).is_some());
        let mut w = request([1.0, 0.0, 0.0]);
        w.coordinates = 7;
        assert!(check(&w).is_some());
        let mut w = request([1.0, 0.0, 0.0]);
        w.flags = wrench_flags::HOLD;
        let (f, _, flags) = allocate(&rotors, &w);
        assert_eq!(flags, rotor_flags::SAFE_OUTPUT);
        assert!(f.iter().all(|&v| v == rotors.thrust_min));
    }
}
