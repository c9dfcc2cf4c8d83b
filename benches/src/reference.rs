//! The two references of the latency benchmark, run by the same binary:
//!
//! - **probe**: cyclictest's measurement — an empty fixed-rate loop at the
//!   controller's core and priority, recording how late it wakes;
//! - **socket pipeline**: the same chain (plant → estimator → controller →
//!   allocator → plant) with the same model computations, the same messages
//!   and the same pinning, but every iceoryx2 hop replaced by a Unix-domain
//!   datagram socket (blocking `recv` where the set blocks on an iceoryx2
//!   listener, non-blocking drain where the set reads the newest sample).
//!
//! And the CPU hog the benchmark starts and stops itself.

use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, Result, bail};
use nalgebra::{Vector2, Vector3, Vector6};
use rollo_interfaces::{
    Header, ImuSample, PositionFix, RotorCommand, StateEstimate, WrenchRequest,
};
use rollo_model::geometry::ContactGeometry;
use rollo_model::plant::Plant;
use rollo_model::terrain::Terrain;
use rollo_runtime::clock::{FixedRate, now_ns};
use rollo_runtime::config::RunConfig;
use rollo_runtime::histogram::Latency;
use rollo_runtime::lifecycle::{ready_and_wait_for_start, terminating};
use rollo_runtime::process::Process;
use rollo_runtime::results::ServiceResult;

/// The counters of the bench's own processes (the probe, the socket
/// pipeline's stages and the wake chain's), each filling what it counts.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct StageCounts {
    /// The probe's and the socket controller's cycles.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cycles: Option<u64>,
    /// Their deadline misses (by the set's rules, `rollo_runtime::counts::ControllerCounts`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub deadline_misses: Option<u64>,
    /// The socket plant's steps.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub steps: Option<u64>,
    /// The socket estimator's estimates.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub estimates: Option<u64>,
    /// The samples a wake-chain stage handed on.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub samples: Option<u64>,
}

/// The stages of the socket pipeline, in start order.
pub const SOCKET_STAGES: [&str; 4] = ["plant", "estimator", "controller", "allocator"];

const FIX: u8 = 1;
const IMU: u8 = 2;
const ESTIMATE: u8 = 3;
const WRENCH: u8 = 4;
const ROTOR: u8 = 5;

/// `[tag, bytes of T]`.
fn encode<T: Copy>(tag: u8, v: &T, buf: &mut Vec<u8>) {
    buf.clear();
    buf.push(tag);
    // SAFETY: T is one of the interfaces' #[repr(C)] plain-data messages,
    // whose fields are f64/u64/u32 laid out without implicit padding (each
    // has explicit `reserved` fields where alignment would insert some), so
    // every byte of the value is initialised.
    #[allow(unsafe_code)]
    let bytes = unsafe { std::slice::from_raw_parts((v as *const T).cast::<u8>(), size_of::<T>()) };
    buf.extend_from_slice(bytes);
}

fn decode<T: Copy>(b: &[u8]) -> Option<T> {
    if b.len() != size_of::<T>() {
        return None;
    }
    // SAFETY: the length matches and every bit pattern is a valid value of
    // the interfaces' messages (floats and integers only); read_unaligned
    // copes with the byte buffer's alignment.
    #[allow(unsafe_code)]
    Some(unsafe { std::ptr::read_unaligned(b.as_ptr().cast::<T>()) })
}

fn socket(dir: &Path, name: &str) -> Result<UnixDatagram> {
    let p = dir.join(name);
    let _ = std::fs::remove_file(&p);
    UnixDatagram::bind(&p).with_context(|| format!("binding {}", p.display()))
}

fn send(s: &UnixDatagram, dir: &Path, to: &str, buf: &[u8]) {
    // A peer not yet there or a full buffer drops the message, as a
    // safe-overflow iceoryx2 service would; the receiver's staleness checks see it.
    let _ = s.send_to(buf, dir.join(to));
}

/// Runs one stage of the socket pipeline (`rollo reference-stage NAME`).
pub fn run_stage(name: &str, cfg: &RunConfig, dir: &Path) -> Result<()> {
    let started = now_ns();
    let scenario = cfg.scenario()?;
    let realtime = rollo_runtime::rt::apply(&cfg.deployment.plan(name.parse()?));
    let sock = socket(dir, name)?;
    let mut buf = vec![0u8; 1024];
    let mut out = Vec::with_capacity(1024);
    let period = cfg.period_ns();
    let mut r = ServiceResult::new(&format!("uds-{name}"), realtime);
    let epoch = ready_and_wait_for_start(&format!("uds-{name}"))?;
    match name {
        "plant" => {
            sock.set_nonblocking(true)?;
            let mut plant = Plant::new(
                scenario.body,
                scenario.terrain.clone(),
                scenario.initial_state()?,
                cfg.period_s() / f64::from(cfg.deployment.plant.substeps),
            );
            let fix_every = (1.0 / cfg.period_s() / cfg.deployment.plant.fix_rate_hz)
                .round()
                .max(1.0) as u64;
            let mut thrusts = Vector6::zeros();
            let mut clock = FixedRate::new(epoch, period, 0, 0);
            let mut step = 0u64;
            while let Some(_tick) = clock.wait() {
                while let Ok(n) = sock.recv(&mut buf) {
                    if n > 0
                        && buf[0] == ROTOR
                        && let Some(c) = decode::<RotorCommand>(&buf[1..n])
                    {
                        thrusts = Vector6::from(c.thrust);
                    }
                }
                let s = plant.state;
                let (geom, _) = plant.evaluate(&s)?;
                let tau = geom.b().transpose() * scenario.rotors.wrench(&s.q, &thrusts);
                if step > 0 && plant.advance_held(cfg.period_s(), &tau).is_err() {
                    break;
                }
                let s = plant.state;
                let (geom, _) = plant.evaluate(&s)?;
                let origin = now_ns();
                let header = Header::new(step + 1, origin, origin);
                if step.is_multiple_of(fix_every) {
                    let fix = PositionFix {
                        header,
                        sample_time_s: plant.t,
                        position: geom.centre().into(),
                        orientation: [s.q.w, s.q.i, s.q.j, s.q.k],
                        has_orientation: 1,
                        ..PositionFix::default()
                    };
                    encode(FIX, &fix, &mut out);
                    send(&sock, dir, "estimator", &out);
                }
                let imu = ImuSample {
                    header,
                    sample_time_s: plant.t,
                    gyro: (s.q.inverse() * s.omega).into(),
                    accel: [0.0; 3],
                };
                encode(IMU, &imu, &mut out);
                send(&sock, dir, "estimator", &out);
                step += 1;
            }
            r.set_counts(&StageCounts {
                steps: Some(step),
                ..StageCounts::default()
            });
        }
        "estimator" => {
            sock.set_read_timeout(Some(Duration::from_millis(100)))?;
            let mut filter = rollo_estimation::Eskf::new(
                scenario.terrain.clone(),
                rollo_estimator::eskf_params(cfg, &scenario.body, scenario.concavity_margin),
            );
            let mut last_fix: Option<PositionFix> = None;
            let mut seq = 0;
            while !terminating() {
                let Ok(n) = sock.recv(&mut buf) else { continue };
                match buf.first() {
                    Some(&FIX) => last_fix = decode::<PositionFix>(&buf[1..n]),
                    Some(&IMU) => {
                        let Some(imu) = decode::<ImuSample>(&buf[1..n]) else {
                            continue;
                        };
                        let fix = last_fix.filter(|f| f.header.origin_ns == imu.header.origin_ns);
                        let Ok(Some(o)) = filter.update(
                            &rollo_estimator::imu_measurement(&imu),
                            fix.map(|f| rollo_estimator::pose_fix(&f, imu.sample_time_s))
                                .as_ref(),
                        ) else {
                            continue;
                        };
                        seq += 1;
                        let e = rollo_estimator::estimate_message(
                            &o,
                            &imu,
                            seq,
                            now_ns(),
                            cfg.deployment.estimator.estimator_id,
                        );
                        encode(ESTIMATE, &e, &mut out);
                        send(&sock, dir, "controller", &out);
                    }
                    _ => {}
                }
            }
            r.set_counts(&StageCounts {
                estimates: Some(seq),
                ..StageCounts::default()
            });
        }
        "controller" => {
            // Sensor-synchronous, as the set's default: a blocking receive
            // of each estimate, with the estimate allowance as its timeout.
            let cc = &cfg.deployment.controller;
            sock.set_read_timeout(Some(Duration::from_nanos(
                period + cc.estimate_deadline_us * 1000,
            )))?;
            let (mut wake, mut cycle) = (Latency::new(), Latency::new());
            let (mut cycles, mut misses, mut seq) = (0u64, 0u64, 0u64);
            let mut integral = Vector3::zeros();
            let _ = epoch;
            while !terminating() {
                let Ok(n) = sock.recv(&mut buf) else { continue };
                let woke = now_ns();
                if n == 0 || buf[0] != ESTIMATE {
                    continue;
                }
                let latest = decode::<StateEstimate>(&buf[1..n]);
                cycles += 1;
                if let Some(e) = latest {
                    wake.record_ns(woke.saturating_sub(e.header.publish_ns));
                    let c = Vector2::new(e.contact[0], e.contact[1]);
                    let jet = scenario.terrain.jet(c.x, c.y)?;
                    if let Ok(geom) = ContactGeometry::new(
                        c.x,
                        c.y,
                        &jet,
                        scenario.body.radius,
                        scenario.concavity_margin,
                    ) {
                        let o = rollo_controller::evaluate_on_estimate(
                            &scenario.law,
                            &scenario.body,
                            &geom,
                            &e,
                            &integral,
                            &scenario.law.target_at(e.sample_time_s),
                        );
                        integral += o.integral_rate * cfg.period_s();
                        seq += 1;
                        let w = rollo_controller::wrench_request(&o, &e, seq, now_ns(), 0);
                        encode(WRENCH, &w, &mut out);
                        let published = now_ns();
                        send(&sock, dir, "allocator", &out);
                        cycle.record_ns(published - woke);
                        // The plant takes the command at its next tick.
                        if published > e.header.origin_ns + period {
                            misses += 1;
                        }
                    }
                }
            }
            r.set_counts(&StageCounts {
                cycles: Some(cycles),
                deadline_misses: Some(misses),
                ..StageCounts::default()
            });
            r.histogram("wake", &wake);
            r.histogram("cycle", &cycle);
        }
        "allocator" => {
            sock.set_read_timeout(Some(Duration::from_millis(100)))?;
            let mut e2e = Latency::new();
            let mut seq = 0;
            while !terminating() {
                let Ok(n) = sock.recv(&mut buf) else { continue };
                if buf.first() != Some(&WRENCH) {
                    continue;
                }
                let Some(w) = decode::<WrenchRequest>(&buf[1..n]) else {
                    continue;
                };
                let c = rollo_allocator::allocate(&scenario.rotors, None, &w);
                seq += 1;
                let cmd = RotorCommand {
                    header: Header::new(seq, now_ns(), w.header.origin_ns),
                    ..c
                };
                encode(ROTOR, &cmd, &mut out);
                send(&sock, dir, "plant", &out);
                e2e.record_ns(now_ns().saturating_sub(w.header.origin_ns));
            }
            r.histogram("end_to_end", &e2e);
        }
        other => bail!("no socket stage `{other}`"),
    }
    Ok(r.write(&cfg.out_dir, started)?)
}

/// Runs the bare timer probe (`rollo reference-probe`): an empty loop at
/// the controller's period, core and priority, for the run's duration.
pub fn run_probe(cfg: &RunConfig) -> Result<()> {
    let started = now_ns();
    let realtime = rollo_runtime::rt::apply(&cfg.deployment.plan(Process::Controller));
    let epoch = ready_and_wait_for_start("probe")?;
    let period = cfg.period_ns();
    let mut clock = FixedRate::new(epoch, period, cfg.deployment.controller.phase_us * 1000, 0);
    let mut wake = Latency::new();
    let (mut cycles, mut misses) = (0u64, 0u64);
    let end = epoch + (cfg.duration_s * 1e9) as u64;
    while let Some(tick) = clock.wait() {
        wake.record_ns(tick.lateness_ns());
        cycles += 1;
        // A wake later than the period is a miss the set could not avoid either.
        misses += tick.skipped
            + u64::from(tick.lateness_ns() > period - cfg.deployment.controller.phase_us * 1000);
        if tick.woke_ns >= end {
            break;
        }
    }
    let mut r = ServiceResult::new("probe", realtime);
    r.set_counts(&StageCounts {
        cycles: Some(cycles),
        deadline_misses: Some(misses),
        ..StageCounts::default()
    });
    r.histogram("wake", &wake);
    Ok(r.write(&cfg.out_dir, started)?)
}

/// Spins on one core until terminated (`rollo hog --core C`): the load of
/// the benchmark's loaded runs, under the normal scheduler.
pub fn run_hog(core: usize) -> Result<()> {
    rollo_runtime::lifecycle::install_signal_handlers();
    let plan = rollo_runtime::rt::RealtimePlan {
        core: Some(core),
        priority: 0,
        lock_memory: false,
    };
    let _ = rollo_runtime::rt::apply(&plan);
    let mut x = 1u64;
    while !terminating() {
        for _ in 0..100_000 {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
        }
        std::hint::black_box(x);
    }
    Ok(())
}

/// Where the socket stages bind.
pub fn socket_dir(out: &Path) -> PathBuf {
    out.join("sockets")
}
