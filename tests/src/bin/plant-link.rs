//! The flight controller's inside, for the closed loop through DDS
//! (`tests/tests/px4_loop.rs`): it carries a plant's samples, on the
//! plant's own prefix, to the fake PX4 (`tests/px4/fake_px4.py
//! --plant-link`) over a Unix datagram socket, and the motor thrusts the
//! fake PX4 gets from the set back to the plant as its rotor commands — as
//! PX4's sensor drivers and its mixer's outputs would. Nothing here speaks
//! DDS: the fake does, on another implementation than the set's.
//!
//! `plant-link --prefix Q --dir D --out LINK.json`; binds `D/link.sock`,
//! sends to `D/fake.sock`; stops on SIGTERM and writes what it measured:
//! each sample's sample-to-motor latency (its time to the arrival here of
//! the first command answering it), and how many samples and commands it
//! carried.
//!
//! Datagrams, little-endian: `I` origin_ns u64, instant_ns u64, gyro
//! 3×f64 (rad/s, body FLU), accel 3×f64 (m/s², body FLU); `F` origin_ns
//! u64, instant_ns u64, position 3×f64 (m, ENU), orientation 4×f64 (w, x,
//! y, z: FLU body to ENU), position std f64 (m), orientation std f64
//! (rad), has_orientation u32; back, `M` origin_ns u64 (the sample the
//! command answers), thrust 6×f64 (N, by MODEL.md's rotor). `origin_ns` is
//! when the plant published the sample; `instant_ns` the instant it is of
//! (the plant's epoch, read from `D/epoch`, plus its sample time), which
//! PX4 stamps, as it stamps an IMU sample with its sampling time and not
//! with when it was handed on. All times CLOCK_MONOTONIC.

use std::collections::VecDeque;
use std::os::fd::AsFd;
use std::os::unix::net::UnixDatagram;
use std::path::PathBuf;

use anyhow::{Context, Result, anyhow};
use rollo_interfaces::{Header, ImuSample, PositionFix, RotorCommand, topics};
use rollo_runtime::clock::now_ns;
use rollo_runtime::histogram::Latency;
use rollo_runtime::ipc::{SetNode, listener_fd, wait_fds_until};
use rollo_runtime::lifecycle::{install_signal_handlers, terminating};

fn arg(args: &[String], name: &str) -> Result<String> {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .cloned()
        .with_context(|| format!("usage: plant-link --prefix Q --dir D --out F (no {name})"))
}

fn f64s(b: &[u8]) -> impl Iterator<Item = f64> + '_ {
    b.chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
}

fn main() -> Result<()> {
    install_signal_handlers();
    let args: Vec<String> = std::env::args().collect();
    let prefix = arg(&args, "--prefix")?;
    let dir = PathBuf::from(arg(&args, "--dir")?);
    let out = PathBuf::from(arg(&args, "--out")?);
    let node = SetNode::new(&prefix, "link")?;
    let imu = node.subscriber::<ImuSample>(topics::IMU)?;
    let imu_event = node.listener(topics::IMU)?;
    let fixes = node.subscriber::<PositionFix>(topics::POSITION)?;
    let rotors = node.publisher::<RotorCommand>(topics::ROTORS)?;
    let rotors_event = node.notifier(topics::ROTORS)?;
    let link = dir.join("link.sock");
    let _ = std::fs::remove_file(&link);
    let sock = UnixDatagram::bind(&link).with_context(|| format!("binding {}", link.display()))?;
    sock.set_nonblocking(true)?;
    let fake = dir.join("fake.sock");
    println!("READY");

    // The samples carried lately: (origin ns, scenario time s, answered).
    let mut recent: VecDeque<(u64, f64, bool)> = VecDeque::with_capacity(256);
    let mut latency = Latency::new();
    let (mut samples, mut sent_fixes, mut commands, mut unsent) = (0u64, 0u64, 0u64, 0u64);
    let mut seq = 0u64;
    let mut buf = [0u8; 256];
    // The plant's epoch, written by the test before the plant starts.
    let mut epoch_ns: Option<u64> = None;
    let mut instant = |sample_time_s: f64| -> Result<u64> {
        if epoch_ns.is_none() {
            let f = dir.join("epoch");
            let text = std::fs::read_to_string(&f)
                .with_context(|| format!("a sample before {}", f.display()))?;
            epoch_ns = Some(
                text.trim()
                    .parse()
                    .with_context(|| f.display().to_string())?,
            );
        }
        Ok(epoch_ns.expect("read above") + (sample_time_s * 1e9).round() as u64)
    };
    while !terminating() {
        let _ = imu_event.try_wait(|_| {});
        while let Some(f) = fixes.receive()? {
            let mut d = vec![b'F'];
            d.extend(f.header.origin_ns.to_le_bytes());
            d.extend(instant(f.sample_time_s)?.to_le_bytes());
            for v in f
                .position
                .iter()
                .chain(&f.orientation)
                .chain([&f.position_std_m, &f.orientation_std_rad])
            {
                d.extend(v.to_le_bytes());
            }
            d.extend(f.has_orientation.to_le_bytes());
            unsent += u64::from(sock.send_to(&d, &fake).is_err());
            sent_fixes += 1;
        }
        while let Some(s) = imu.receive()? {
            let mut d = vec![b'I'];
            d.extend(s.header.origin_ns.to_le_bytes());
            d.extend(instant(s.sample_time_s)?.to_le_bytes());
            for v in s.gyro.iter().chain(&s.accel) {
                d.extend(v.to_le_bytes());
            }
            unsent += u64::from(sock.send_to(&d, &fake).is_err());
            if recent.len() == 256 {
                recent.pop_front();
            }
            recent.push_back((s.header.origin_ns, s.sample_time_s, false));
            samples += 1;
        }
        while let Ok(n) = sock.recv(&mut buf) {
            if n != 57 || buf[0] != b'M' {
                continue;
            }
            let now = now_ns();
            let origin = u64::from_le_bytes(buf[1..9].try_into().expect("8 bytes"));
            let mut thrust = [0.0; 6];
            for (t, v) in thrust.iter_mut().zip(f64s(&buf[9..57])) {
                *t = v;
            }
            // The first command answering a sample measures its sample to
            // motor latency; later ones for it are the set's holds.
            let answered = recent.iter_mut().find(|r| r.0 == origin);
            let sample_time_s = answered.as_ref().map_or(f64::NAN, |r| r.1);
            if let Some(r) = answered
                && !r.2
            {
                r.2 = true;
                latency.record_ns(now.saturating_sub(origin));
            }
            seq += 1;
            rotors
                .send_copy(RotorCommand {
                    header: Header::new(seq, now, origin),
                    sample_time_s,
                    thrust,
                    predicted_normal_force: f64::NAN,
                    predicted_tangential_force: f64::NAN,
                    ..RotorCommand::default()
                })
                .map_err(|e| anyhow!("publishing rotor command: {e:?}"))?;
            rotors_event
                .notify()
                .map_err(|e| anyhow!("notifying: {e:?}"))?;
            commands += 1;
        }
        wait_fds_until(&[listener_fd(&imu_event), sock.as_fd()], u64::MAX);
    }
    let s = latency.summary();
    let report = format!(
        "{{\"samples\": {samples}, \"fixes\": {sent_fixes}, \"commands\": {commands}, \"unsent\": {unsent}, \
         \"sample_to_motor_us\": {{\"p50\": {}, \"p99\": {}, \"max\": {}}}}}\n",
        s.p50_us, s.p99_us, s.max_us
    );
    std::fs::write(&out, report).with_context(|| format!("writing {}", out.display()))?;
    let _ = std::fs::remove_file(&link);
    Ok(())
}
