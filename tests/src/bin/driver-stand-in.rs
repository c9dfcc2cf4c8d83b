//! A stand-in for the robot's drivers, apart from the set: it speaks the
//! driver contract (IMU samples with their event at the set's rate, pose
//! fixes at 50 Hz; rotor commands consumed) for a sphere held still at the
//! scenario's start, and prints how many rotor commands it took. The system
//! tests run `rollo up --without plant` with it in the plant's place.
//!
//! `driver-stand-in --run RUN.toml`; stops on SIGTERM.

use anyhow::{Context, Result};
use nalgebra::Vector3;
use rollo_interfaces::{Header, ImuSample, PositionFix, RotorCommand, topics};
use rollo_runtime::clock::{FixedRate, now_ns};
use rollo_runtime::config::RunConfig;
use rollo_runtime::ipc::SetNode;
use rollo_runtime::lifecycle::{install_signal_handlers, terminating};

fn main() -> Result<()> {
    install_signal_handlers();
    let args: Vec<String> = std::env::args().collect();
    let run = args
        .iter()
        .position(|a| a == "--run")
        .and_then(|i| args.get(i + 1))
        .context("usage: driver-stand-in --run RUN.toml")?;
    let cfg = RunConfig::load(std::path::Path::new(run))?;
    let scenario = cfg.scenario()?;
    let s0 = scenario.initial_state()?;
    let jet = rollo_model::terrain::Terrain::jet(&scenario.terrain, s0.contact.x, s0.contact.y)?;
    let geom = rollo_model::geometry::ContactGeometry::new(
        s0.contact.x,
        s0.contact.y,
        &jet,
        scenario.body.radius,
        scenario.concavity_margin,
    )?;
    let node = SetNode::new(&cfg.prefix, "driver")?;
    let imu = node.publisher::<ImuSample>(topics::IMU)?;
    let imu_event = node.notifier(topics::IMU)?;
    let fixes = node.publisher::<PositionFix>(topics::POSITION)?;
    let rotors = node.subscriber::<RotorCommand>(topics::ROTORS)?;
    // At rest: no rotation; the specific force is gravity's reaction, in the body frame.
    let specific = s0.q.inverse() * Vector3::new(0.0, 0.0, scenario.body.gravity);
    let q = [s0.q.w, s0.q.i, s0.q.j, s0.q.k];
    let epoch = now_ns() + 10_000_000;
    let mut clock = FixedRate::new(epoch, cfg.period_ns(), 0, 0);
    let fix_every = (1.0 / (50.0 * cfg.period_s())).round().max(1.0) as u64;
    let (mut k, mut commands) = (0u64, 0u64);
    while let Some(_tick) = clock.wait() {
        if terminating() {
            break;
        }
        let now = now_ns();
        let t = (now - epoch) as f64 * 1e-9;
        let header = Header::new(k + 1, now, now);
        if k.is_multiple_of(fix_every) {
            fixes
                .send_copy(PositionFix {
                    header: Header::new(k / fix_every + 1, now, now),
                    sample_time_s: t,
                    position: geom.centre().into(),
                    orientation: q,
                    position_std_m: 0.0,
                    orientation_std_rad: 0.0,
                    has_orientation: 1,
                    reserved: 0,
                })
                .map_err(|e| anyhow::anyhow!("publishing fix: {e:?}"))?;
        }
        imu.send_copy(ImuSample {
            header,
            sample_time_s: t,
            gyro: [0.0; 3],
            accel: specific.into(),
        })
        .map_err(|e| anyhow::anyhow!("publishing IMU sample: {e:?}"))?;
        imu_event
            .notify()
            .map_err(|e| anyhow::anyhow!("notifying: {e:?}"))?;
        while rotors.receive()?.is_some() {
            commands += 1;
        }
        k += 1;
    }
    println!("driver-stand-in: {k} IMU samples, {commands} rotor commands");
    Ok(())
}
