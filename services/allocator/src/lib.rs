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
use rollo_interfaces::validate::{self, Inbox, Reject};
use rollo_interfaces::{
    Diagnostics, Header, RotorCommand, WrenchRequest, process_name, rotor_flags, topics,
    wrench_flags,
};
use rollo_model::allocation::RotorGeometry;
use rollo_model::allocation::bounded::{Allocator, ContactModel};
use rollo_model::simulation::Actuation;
use rollo_runtime::clock::now_ns;
use rollo_runtime::counts::AllocatorCounts;
use rollo_runtime::faults::Injector;
use rollo_runtime::histogram::Latency;
use rollo_runtime::ipc::origin;
use rollo_runtime::ipc::wait_chain_until;
use rollo_runtime::lifecycle::terminating;
use rollo_runtime::process::Process;
use rollo_runtime::service::ProcessContext;

/// This process of the set.
pub const PROCESS: Process = Process::Allocator;

/// Why request `w`, received at `now_ns`, is refused (the contract's
/// [`validate::wrench`]), or `Ok` if it is usable.
pub fn check(w: &WrenchRequest, now: impl Into<validate::Now>) -> Result<(), Reject> {
    validate::wrench(w, now)
}

/// The thrusts (N) for request `w` on `rotors`: the safe output for a hold;
/// otherwise the bounded allocation when `bounded` is given, the
/// minimum-norm ideal one when not. The command's header is left to the caller.
pub fn allocate(
    rotors: &RotorGeometry,
    bounded: Option<&mut Allocator>,
    w: &WrenchRequest,
) -> RotorCommand {
    let safe = Vector6::repeat(rotors.thrust_min);
    let mut cmd = RotorCommand {
        sample_time_s: w.sample_time_s,
        wrench_sequence: w.header.seq,
        thrust: safe.into(),
        predicted_normal_force: f64::NAN,
        predicted_tangential_force: f64::NAN,
        ..RotorCommand::default()
    };
    if w.flags & wrench_flags::HOLD != 0 {
        cmd.flags = rotor_flags::SAFE_OUTPUT;
        return cmd;
    }
    let g = Matrix6x3::from_fn(|i, j| w.g_transpose[j][i]);
    let q = UnitQuaternion::new_normalize(Quaternion::new(
        w.orientation[0],
        w.orientation[1],
        w.orientation[2],
        w.orientation[3],
    ));
    let tau = Vector3::from(w.generalized_force);
    if let Some(a) = bounded {
        let per_tau = w.contact_force_per_generalized_force;
        let contact = (validate::all_finite(&w.contact_force_without_rotors)
            && validate::all_finite(&w.contact_normal)
            && per_tau.iter().all(|r| validate::all_finite(r)))
        .then(|| ContactModel {
            force_without_rotors: Vector3::from(w.contact_force_without_rotors),
            normal: Vector3::from(w.contact_normal),
            force_per_generalized_force: nalgebra::Matrix3::from_fn(|i, j| per_tau[i][j]),
        });
        let r = a.solve_at(w.sample_time_s, &g, &q, &tau, contact.as_ref());
        cmd.thrust = r.thrusts.into();
        cmd.unallocated = r.residual.into();
        cmd.at_lower = r.at_lower;
        cmd.at_upper = r.at_upper;
        cmd.iterations = r.iterations;
        cmd.predicted_normal_force = r.normal_force;
        cmd.predicted_tangential_force = r.tangential_force;
        for (on, flag) in [
            (r.saturated(&tau), rotor_flags::SATURATED),
            (r.normal_force_low, rotor_flags::NORMAL_FORCE_LOW),
            (r.slip_risk, rotor_flags::SLIP_RISK),
            (r.capped, rotor_flags::ITERATION_CAP),
        ] {
            if on {
                cmd.flags |= flag;
            }
        }
        return cmd;
    }
    let (f, residual, flags) = ideal(rotors, &g, &q, &tau);
    cmd.thrust = f.into();
    cmd.unallocated = residual.into();
    cmd.flags = flags;
    cmd
}

fn ideal(
    rotors: &RotorGeometry,
    g: &Matrix6x3<f64>,
    q: &UnitQuaternion<f64>,
    tau: &Vector3<f64>,
) -> (Vector6<f64>, Vector3<f64>, u32) {
    let safe = Vector6::repeat(rotors.thrust_min);
    match rotors.allocate_ideal(g, q, tau) {
        Some(f) => {
            let residual = tau - g.transpose() * rotors.wrench(q, &f);
            (f, residual, 0)
        }
        None => (
            safe,
            *tau,
            rotor_flags::SAFE_OUTPUT | rotor_flags::SATURATED,
        ),
    }
}

rollo_runtime::service!(
    /// The rotor allocator as a process of the set.
    AllocatorService,
    PROCESS,
    run
);

/// Runs the allocator until termination.
pub fn run(ctx: &ProcessContext) -> Result<()> {
    let cfg = &ctx.cfg;
    let node = &ctx.node;
    let scenario = cfg.scenario()?;
    let rotors = scenario.rotors;
    rotors
        .check()
        .map_err(|e| anyhow!("rotor geometry refused: {e}"))?;
    let wrench_sub = node.subscriber::<WrenchRequest>(topics::WRENCH)?;
    let wrench_listener = node.chain_listener(topics::WRENCH, cfg.deployment.events)?;
    let rotor_pub = node.publisher::<RotorCommand>(topics::ROTORS)?;
    let rotor_notify = node.notifier(topics::ROTORS)?;
    let diag_pub = node.publisher::<Diagnostics>(topics::DIAGNOSTICS)?;
    let stale =
        Duration::from_nanos(cfg.deployment.allocator.stale_wrench_cycles * cfg.period_ns());
    let mut bounded = match scenario.actuation {
        Actuation::Ideal => None,
        Actuation::Bounded(settings) => {
            Some(Allocator::new(rotors, settings).with_response(scenario.rotor_response))
        }
    };
    let mut iterations = Latency::new();
    let mut saturated = 0u64;
    let epoch = ctx.wait_for_start()?;
    let mut inject = Injector::new(&cfg.deployment.faults, topics::ROTORS, epoch);
    let mut seq = 0u64;
    let mut inbox = Inbox::default();
    let (mut safe_outputs, mut commands) = (0u64, 0u64);
    let mut end_to_end = Latency::new();
    let mut compute = Latency::new();
    let (mut hop, mut stage) = (Latency::new(), Latency::new());
    let mut last_request_ns = 0u64;
    let mut safe_since_stale = false;
    while !terminating() {
        // Woken by the wrench request's event. The staleness watchdog is an
        // absolute deadline armed only while the safe output for this gap
        // has not been given: a set without requests does not wake.
        let deadline = if cfg.lockstep || last_request_ns == 0 || safe_since_stale {
            u64::MAX
        } else {
            last_request_ns + stale.as_nanos() as u64
        };
        wait_chain_until(&wrench_listener, deadline);
        let woke = now_ns();
        let mut newest = None;
        while let Some(s) = wrench_sub.receive().context("receiving wrench request")? {
            let w = *s;
            if inbox.admit(origin(&s), w.header.seq, check(&w, cfg.check_now())) {
                newest = Some(w);
            }
        }
        let now = now_ns();
        let mut cmd = match newest {
            Some(w) => {
                // Publish → woken: the wrench hop's wake latency.
                hop.record_ns(woke.saturating_sub(w.header.publish_ns));
                last_request_ns = now;
                safe_since_stale = false;
                let t0 = now_ns();
                let mut c = allocate(&rotors, bounded.as_mut(), &w);
                compute.record_ns(now_ns() - t0);
                c.header.origin_ns = w.header.origin_ns;
                iterations.record_ns(u64::from(c.iterations));
                c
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
                RotorCommand {
                    header: Header::new(0, 0, now),
                    thrust: [rotors.thrust_min; 6],
                    predicted_normal_force: f64::NAN,
                    predicted_tangential_force: f64::NAN,
                    flags: rotor_flags::SAFE_OUTPUT,
                    ..RotorCommand::default()
                }
            }
        };
        if cmd.flags & rotor_flags::SAFE_OUTPUT != 0 {
            safe_outputs += 1;
        }
        if cmd.flags & rotor_flags::SATURATED != 0 {
            saturated += 1;
        }
        seq += 1;
        cmd.header.seq = seq;
        cmd.header.publish_ns = now_ns();
        let origin = cmd.header.origin_ns;
        let wseq = cmd.wrench_sequence;
        let flags = cmd.flags;
        inject
            .send(&rotor_pub, cmd)
            .context("publishing rotor command")?;
        let published = now_ns();
        if wseq != 0 {
            // Woken to published: the allocator's stage.
            stage.record_ns(published - woke);
        }
        rotor_notify.notify().context("notifying rotor command")?;
        commands += 1;
        // End to end is from a fresh sensor sample to its rotor command: a
        // hold (stale or missing estimate) or the safe output is not one.
        if wseq != 0 && flags & rotor_flags::SAFE_OUTPUT == 0 {
            end_to_end.record_ns(published.saturating_sub(origin));
        }
        if commands.is_multiple_of(100) {
            let s = end_to_end.summary();
            diag_pub
                .send_copy(Diagnostics {
                    header: Header::new(commands / 100, now_ns(), 0),
                    process: process_name(PROCESS.name()),
                    handled: commands,
                    rejected: inbox.rejections.total(),
                    stale: inbox.rejections.of(Reject::TooOld),
                    deadline_misses: 0,
                    fallbacks: safe_outputs,
                    latency_us: [s.p50_us, s.p99_us, s.p999_us, s.p9999_us, s.max_us],
                })
                .context("publishing diagnostics")?;
        }
    }
    // Stopping (the run's end, a signal, the launcher's death): the rotors'
    // safe output is the last command the allocator leaves in force.
    seq += 1;
    let now = now_ns();
    rotor_pub
        .send_copy(RotorCommand {
            // Past the injector, numbered after what it sent (a drill's
            // gaps shift the numbers): else the plant refuses it as a repeat.
            header: Header::new(inject.sequence(seq), now, now),
            thrust: [rotors.thrust_min; 6],
            predicted_normal_force: f64::NAN,
            predicted_tangential_force: f64::NAN,
            flags: rotor_flags::SAFE_OUTPUT,
            ..RotorCommand::default()
        })
        .context("publishing the final safe output")?;
    rotor_notify.notify().context("notifying rotor command")?;
    let mut r = ctx.result();
    r.mark("final_safe_output", now);
    r.set_counts(&AllocatorCounts {
        commands,
        final_safe_output: 1,
        rejected_requests: inbox.rejections.total(),
        faults_injected: inject.injected,
        safe_outputs,
        saturated_commands: saturated,
        inputs: inbox.counters("wrench").collect(),
    });
    r.histogram("end_to_end", &end_to_end);
    r.histogram("allocation_compute", &compute);
    r.histogram("wrench_hop", &hop);
    r.histogram("stage", &stage);
    r.histogram("allocation_iterations", &iterations);
    Ok(ctx.write(r)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rollo_interfaces::coordinates;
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
        assert_eq!(check(&w, 0), Ok(()));
        let c = allocate(&rotors, None, &w);
        assert_eq!(c.flags, 0);
        assert!(
            Vector3::from(c.unallocated).norm() < 1e-12,
            "residual {:?}",
            c.unallocated
        );
        assert!(c.thrust.iter().all(|v| v.is_finite()));
        let mut b = Allocator::new(
            rotors,
            rollo_model::allocation::bounded::AllocatorSettings::default(),
        );
        let c = allocate(&rotors, Some(&mut b), &w);
        assert!(
            c.thrust
                .iter()
                .all(|v| (rotors.thrust_min..=rotors.thrust_max).contains(v))
        );
    }

    #[test]
    fn bad_requests_are_rejected_and_a_hold_gives_the_safe_output() {
        let rotors = RotorGeometry::hexacopter_default();
        let mut w = request([1.0, 0.0, 0.0]);
        w.generalized_force[1] = f64::NAN;
        assert!(check(&w, 0).is_err());
        let mut w = request([1.0, 0.0, 0.0]);
        w.g_transpose[2][4] = f64::INFINITY;
        assert!(check(&w, 0).is_err());
        let mut w = request([1.0, 0.0, 0.0]);
        w.orientation = [0.9, 0.0, 0.0, 0.0];
        assert!(check(&w, 0).is_err());
        let mut w = request([1.0, 0.0, 0.0]);
        w.coordinates = 7;
        assert!(check(&w, 0).is_err());
        let mut w = request([1.0, 0.0, 0.0]);
        w.flags = wrench_flags::HOLD;
        let c = allocate(&rotors, None, &w);
        assert_eq!(c.flags, rotor_flags::SAFE_OUTPUT);
        assert!(c.thrust.iter().all(|&v| v == rotors.thrust_min));
    }
}
