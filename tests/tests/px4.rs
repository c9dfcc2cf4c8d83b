//! The PX4 driver against a stand-in for PX4 on another DDS implementation
//! (PyPI `cyclonedds`, `tests/px4/fake_px4.py`), every DDS participant in a
//! network namespace of this test's own with only loopback up: no DDS
//! packet leaves the machine.

mod common;

use std::path::Path;
use std::process::Output;

use rollo_interfaces::{ImuSample, RotorCommand, rotor_flags, topics};
use rollo_runtime::counts::Px4Counts;
use rollo_runtime::results::ServiceResult;
use serde_json::Value;

const PX4_EXE: &str = env!("CARGO_BIN_EXE_px4-under-test");
const G: f64 = 9.81;

/// Runs `script` in a network namespace of its own ([`common::netns`]).
fn in_netns(script: &str) -> Output {
    common::netns::command(script)
        .env("ROLLO_PX4", PX4_EXE)
        .output()
        .expect("unshare")
}

fn json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

/// The scenario's start: the sphere's centre (m, inertial ENU).
fn start_centre(scenario: &str) -> [f64; 3] {
    let preset = rollo::launcher::scenario_preset(scenario).unwrap();
    let s = rollo_runtime::scenario::ScenarioConfig::from_scenario(&preset)
        .build(scenario)
        .unwrap();
    let s0 = s.initial_state().unwrap();
    let jet = rollo_model::terrain::Terrain::jet(&s.terrain, s0.contact.x, s0.contact.y).unwrap();
    let geom = rollo_model::geometry::ContactGeometry::new(
        s0.contact.x,
        s0.contact.y,
        &jet,
        s.body.radius,
        s.concavity_margin,
    )
    .unwrap();
    geom.centre().into()
}

struct Run {
    dir: tempfile::TempDir,
    prefix: String,
    out: std::path::PathBuf,
    fake: Value,
    /// The driver's counters (its `px4.json`).
    counts: Px4Counts,
    shell: String,
}

/// One set with the PX4 driver and a fake PX4 in one namespace: the set
/// runs at most `duration` s at `rate_hz`; `ops` is shell run meanwhile
/// (with $ROLLO, $P, $D the test's folder and $UP the launcher's pid set;
/// it may end the run early as an operator does, `kill -TERM $UP`). The
/// fake ends when the set has.
fn run(name: &str, rate_hz: f64, duration: f64, fake_args: &str, ops: &str) -> Option<Run> {
    // One set at a time: each is a real-time set of its own (five
    // processes, FIFO where allowed, and a Python PX4 at up to 1 kHz), and
    // two at once on 2 cores measure each other, not the driver.
    static ONE_SET: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _one = ONE_SET.lock().unwrap_or_else(|e| e.into_inner());
    if !common::netns::possible() {
        return None;
    }
    let py = common::python::with_packages(&[("cyclonedds==11.0.1", "cyclonedds")])?;
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("set");
    let prefix = format!("px4{name}{}", std::process::id());
    let scripts = Path::new(env!("CARGO_MANIFEST_DIR")).join("px4");
    let config = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/px4.toml");
    let c = start_centre("robot-trajectory");
    let period_us = (1e6 / rate_hz).round() as u64;
    // The controller's timings scale with the period: px4.toml's are for
    // 250 Hz; at 1 kHz robot.toml's (as deploy/px4.toml says).
    let timings = if period_us < 4000 {
        "--set controller.phase_us=250 --set controller.estimate_deadline_us=500 \
         --set controller.terrain_deadline_us=300"
    } else {
        ""
    };
    let pythonpath = py.shell_env();
    let script = format!(
        "ROLLO={rollo} P={prefix} D={dir}; export ROLLO P D; \
         {pythonpath}{py} {fake} --rate-hz {rate_hz} --duration {fd} --centre {cx} {cy} {cz} \
           --record {dir}/fake.json {fake_args} > {dir}/fake.log 2>&1 & FAKE=$!; \
         $ROLLO up --config {config} --without plant --scenario robot-trajectory --duration {duration} \
           --ideal-sensors --prefix $P --out {out} --record {dir}/run.mcap \
           --set period_us={period_us} --set px4.link_latency_us=0 {timings} > {dir}/up.log 2>&1 & UP=$!; \
         {ops}; wait $UP; echo up=$?; kill -TERM $FAKE; wait $FAKE; echo fake=$?",
        rollo = common::ROLLO,
        py = py.exe.display(),
        fake = scripts.join("fake_px4.py").display(),
        fd = duration + 4.0,
        cx = c[0],
        cy = c[1],
        cz = c[2],
        dir = dir.path().display(),
        config = config.display(),
        out = out.display(),
    );
    let o = in_netns(&script);
    let shell = String::from_utf8_lossy(&o.stdout).into_owned();
    let log = |f: &str| std::fs::read_to_string(dir.path().join(f)).unwrap_or_default();
    assert!(
        shell.contains("up=0") && shell.contains("fake=0"),
        "{shell}\n{}\n--- up.log\n{}\n--- fake.log\n{}\n--- px4.log\n{}",
        String::from_utf8_lossy(&o.stderr),
        log("up.log"),
        log("fake.log"),
        std::fs::read_to_string(out.join("px4.log")).unwrap_or_default()
    );
    Some(Run {
        prefix,
        fake: json(&dir.path().join("fake.json")),
        out: out.clone(),
        counts: ServiceResult::read_counts(&out).unwrap(),
        dir,
        shell,
    })
}

/// The messages of `topic` in the run's recording.
fn recorded<T: rollo_interfaces::schema::Message>(r: &Run, topic: &str) -> Vec<T> {
    let buf = std::fs::read(r.dir.path().join("run.mcap")).unwrap();
    let channel = rollo_interfaces::service_name(&r.prefix, topic);
    mcap::MessageStream::new(&buf)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == channel)
        .map(|m| rollo_interfaces::schema::from_cdr::<T>(&m.data).expect(T::NAME))
        .collect()
}

fn controls(m: &Value) -> Vec<f64> {
    m[3].as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap_or(f64::NAN))
        .collect()
}

fn driven(m: &Value) -> bool {
    !controls(m)[0].is_nan()
}

fn check_driver_against_fake(rate_hz: f64) {
    // As an operator would: once the fake's bad samples are all sent (a
    // second into the chain's run), arm, then a second and a half of the
    // heartbeat later switch to offboard, let it fly 2.5 s, and stop the
    // set. Each step waits for the one before, not for a guessed time: a
    // loaded machine starts the set and sends the burst slower.
    let ops = "i=0; while [ ! -e $D/burst.done ] && [ $i -lt 600 ]; do sleep 0.05; i=$((i+1)); done; \
               $ROLLO px4 arm --prefix $P; sleep 1.5; $ROLLO px4 offboard --prefix $P; \
               sleep 2.5; kill -TERM $UP";
    let Some(r) = run(
        &format!("{}", rate_hz as u64),
        rate_hz,
        60.0,
        "--malformed 1000 --burst-done $D/burst.done",
        ops,
    ) else {
        return;
    };
    let period = 1.0 / rate_hz;
    // Arming and the mode switch only on request, each once, in order.
    let cmds: Vec<(u64, f64, f64)> = r.fake["commands"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            (
                c[1].as_u64().unwrap(),
                c[2].as_f64().unwrap(),
                c[3].as_f64().unwrap(),
            )
        })
        .collect();
    assert_eq!(cmds, vec![(400, 1.0, 0.0), (176, 1.0, 6.0)], "{}", r.shell);
    assert!(r.shell.contains("rollo px4 arm: done"), "{}", r.shell);
    assert!(r.shell.contains("rollo px4 offboard: done"), "{}", r.shell);
    // The heartbeat: direct actuator control, at 20 Hz while the motors
    // are driven. Times here are the driver's send stamps (`timestamp`, PX4's
    // clock, s): the fake's own arrival times carry its Python listener's lag.
    let stamp_s = |v: &Value| v[1].as_u64().unwrap() as f64 * 1e-6;
    let beats: Vec<f64> = r.fake["heartbeats"]
        .as_array()
        .unwrap()
        .iter()
        .inspect(|b| assert_eq!(b[2].as_bool(), Some(true)))
        .map(stamp_s)
        .collect();
    assert!(beats.len() > 20, "{} heartbeats", beats.len());
    // Every one on PX4's clock (none before the driver knew it): in order,
    // and none after the fake's last time.
    let fake_end_s = r.fake["imu_stamps"]
        .as_array()
        .unwrap()
        .last()
        .unwrap()
        .as_u64()
        .unwrap() as f64
        * 1e-6;
    assert!(
        beats.windows(2).all(|w| w[0] < w[1]),
        "heartbeat stamps out of order"
    );
    assert!(
        beats.iter().all(|b| (0.0..fake_end_s + 1.0).contains(b)),
        "a heartbeat stamp off PX4's clock: {:?} (PX4 ran to {} s)",
        (beats[0], beats[beats.len() - 1]),
        fake_end_s
    );
    let mut gaps: Vec<f64> = beats.windows(2).map(|w| w[1] - w[0]).collect();
    gaps.sort_by(f64::total_cmp);
    let median = gaps[gaps.len() / 2];
    assert!(
        (0.045..0.056).contains(&median),
        "heartbeat median gap {median} s"
    );
    // Motors: normalised, in the six slots of the table, NaN elsewhere.
    let motors = r.fake["motors"].as_array().unwrap();
    let n_driven = motors.iter().filter(|m| driven(m)).count();
    // Wherever the motors are driven, the heartbeat streams: one within
    // 100 ms (10 Hz) of every driven command.
    for m in motors.iter().filter(|m| driven(m)) {
        let t = stamp_s(m);
        let k = beats.partition_point(|b| *b < t);
        let near = [k.checked_sub(1), Some(k)]
            .into_iter()
            .flatten()
            .filter_map(|i| beats.get(i))
            .map(|b| (b - t).abs())
            .fold(f64::INFINITY, f64::min);
        assert!(
            near <= 0.1,
            "a driven command {near} s from any heartbeat ({m}): {} received of {} sent, largest gap {} s",
            beats.len(),
            r.counts.heartbeats,
            gaps.last().unwrap()
        );
    }
    assert!(
        n_driven as f64 > 2.0 * rate_hz,
        "{n_driven} driven commands"
    );
    for m in motors {
        let c = controls(m);
        assert!(c[6..].iter().all(|v| v.is_nan()));
        if driven(m) {
            assert!(c[..6].iter().all(|v| (0.0..=1.0).contains(v)), "{c:?}");
        } else {
            assert!(c.iter().all(|v| v.is_nan()), "{c:?}");
        }
    }
    assert!(!driven(motors.last().unwrap()));
    // IMU samples reached the set in the shell's frame (FRD -> FLU), at
    // their own times; none of the malformed, foreign-domain or
    // foreign-namespace samples (gyro x 7.25 rad/s) did.
    let imu: Vec<ImuSample> = recorded(&r, topics::IMU);
    assert!(!imu.is_empty(), "no IMU sample in the recording");
    for s in &imu {
        assert_eq!(s.gyro, [0.0; 3], "{s:?}");
        assert!((s.accel[2] - G).abs() < 1e-5 && s.accel[0] == 0.0, "{s:?}");
        assert!(s.header.origin_ns <= s.header.publish_ns);
        assert!(s.header.publish_ns - s.header.origin_ns < 3 * (period * 1e9) as u64);
    }
    assert!(
        imu.windows(2)
            .all(|w| w[1].sample_time_s > w[0].sample_time_s)
    );
    // Each sample's time is its PX4 stamp on this computer's clock (the
    // fake's boot plus its stamp), not its arrival: never before the true
    // time (the map's offset is a lower envelope of the link's latency), and
    // within 0.5 ms of it at the median (the error is the fastest loopback
    // latency in the map's window; `px4.link_latency_us` is 0 here). The
    // tail is the Python fake's and this machine's, reported, not asserted.
    let boot = r.fake["boot_ns"].as_u64().unwrap();
    let sent_ns = |m: &Value| boot + m[1].as_u64().unwrap() * 1000;
    let truth: Vec<u64> = r.fake["imu_stamps"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| boot + v.as_u64().unwrap() * 1000)
        .collect();
    let mut errors: Vec<u64> = imu
        .iter()
        .map(|s| {
            let i = truth.partition_point(|t| *t <= s.header.origin_ns);
            assert!(i > 0, "a sample timed before PX4's first stamp: {s:?}");
            s.header.origin_ns - truth[i - 1]
        })
        .collect();
    errors.sort_unstable();
    let at = |q: f64| errors[((errors.len() - 1) as f64 * q) as usize] as f64 / 1e3;
    eprintln!(
        "rate {rate_hz} Hz: sample-time error p50 {:.1} µs, p99 {:.1} µs, worst {:.1} µs",
        at(0.5),
        at(0.99),
        at(1.0)
    );
    assert!(at(0.5) < 500.0, "sample-time error p50 {} µs", at(0.5));
    // The stop: of the driven commands at most one was sent after the
    // launcher's stop began (its `stopping` time; a command's send time is
    // its `timestamp` on PX4's clock, the fake's boot plus it on ours): the
    // one being written as the signal came; NaN follows, and is the last.
    // (A NaN before the stop is the command timeout's, when the chain fell
    // behind: driving resumes with the next command.) The send times are on
    // the driver's map of PX4's clock, early by the map's error (the
    // samples' time error above, at most its worst). How soon the NaN
    // follows the stop is this machine's scheduling, reported, not asserted.
    let map_error = *errors.last().unwrap();
    let stopping: u64 = std::fs::read_to_string(r.out.join("stopping"))
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    let driven_after_stop = motors
        .iter()
        .filter(|m| driven(m) && sent_ns(m) > stopping)
        .count();
    let first_nan = motors
        .iter()
        .find(|m| !driven(m) && sent_ns(m) + map_error >= stopping)
        .expect("no disarmed output after the stop");
    let after_stop = sent_ns(first_nan) as f64 - stopping as f64;
    eprintln!(
        "rate {rate_hz} Hz: disarmed {:.2} ms after the stop began, {driven_after_stop} driven command(s) after it",
        after_stop * 1e-6
    );
    assert!(
        driven_after_stop <= 1,
        "{driven_after_stop} driven commands after the stop began {stopping}: {}",
        std::fs::read_to_string(r.out.join("px4.log")).unwrap_or_default()
    );
    // Every good sample PX4 sent while the driver ran was taken or refused
    // by a rule and counted (stale: delayed past 3 periods by this
    // machine's stalls; the 1000 stale on purpose are the rest): at most
    // 1 % lost on the best-effort link.
    let (first, last) = (imu[0].header.origin_ns, imu[imu.len() - 1].header.origin_ns);
    let sent = truth
        .iter()
        .filter(|t| (first - 500_000..=last + 500_000).contains(*t))
        .count();
    let c = &r.counts;
    let stale_good = c.refused_stale.saturating_sub(1000);
    assert!(
        (imu.len() as u64 + stale_good) as f64 >= 0.99 * sent as f64,
        "the driver took {} and refused {stale_good} as stale of the {sent} samples sent while it ran: {:?}",
        imu.len(),
        c
    );
    eprintln!(
        "rate {rate_hz} Hz: {} of {sent} samples taken, {stale_good} refused as stale",
        imu.len()
    );
    // Each bad kind is refused for its own reason, 1000 sent of each
    // (best-effort: at most 5 % lost): another layout malformed; NaN and
    // infinity non-finite; 40 rad/s, an invalid accelerometer and a zero
    // stamp out of range; stamps 5 s old stale (good samples delayed past
    // 3 periods by the load are stale too: no upper bound there).
    for (reason, refused, sent) in [
        ("malformed", c.refused_malformed, 1000),
        ("non-finite", c.refused_non_finite, 2000),
        ("out of range", c.refused_out_of_range, 3000),
    ] {
        assert!(
            (sent * 95 / 100..=sent).contains(&refused),
            "{reason} of {sent}: {c:?}"
        );
    }
    assert!(c.refused_stale >= 950, "{c:?}");
    assert_eq!(c.refused_out_of_order, 0, "{c:?}");
    assert_eq!(
        c.imu_samples as usize,
        imu.len(),
        "every IMU sample the driver took is in the recording"
    );
}

#[test]
fn the_driver_against_a_fake_px4_at_250_hz() {
    check_driver_against_fake(250.0);
}

#[test]
fn the_driver_against_a_fake_px4_at_1_khz() {
    check_driver_against_fake(1000.0);
}

/// A PX4 that goes silent: within three periods the motors get NaN and the
/// heartbeat stops, and the set holds (the allocator gives its safe output).
#[test]
fn a_silent_px4_ends_in_the_safe_output() {
    let Some(r) = run("silent", 250.0, 7.0, "--silent-after 4", "true") else {
        return;
    };
    let t0 = r.fake["status"][0][0].as_f64().unwrap();
    let silent_at = t0 + 4.0;
    let motors = r.fake["motors"].as_array().unwrap();
    let after: Vec<&Value> = motors
        .iter()
        .filter(|m| m[0].as_f64().unwrap() > silent_at + 3.0 * 0.004 + 0.01)
        .collect();
    assert!(!after.is_empty(), "a disarmed output after the silence");
    assert!(
        after.iter().all(|m| !driven(m)),
        "motors driven after PX4 fell silent"
    );
    assert!(motors.iter().any(driven), "driven before the silence");
    let beats_after = r.fake["heartbeats"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|b| b[0].as_f64().unwrap() > silent_at + 0.1)
        .count();
    assert_eq!(
        beats_after, 0,
        "the heartbeat went on after PX4 fell silent"
    );
    assert!(r.counts.disarms >= 1);
    let after: Vec<RotorCommand> = recorded::<RotorCommand>(&r, topics::ROTORS)
        .into_iter()
        .filter(|c| c.header.publish_ns as f64 * 1e-9 > silent_at + 0.05)
        .collect();
    assert!(!after.is_empty(), "the set went quiet instead of holding");
    assert!(
        after
            .iter()
            .all(|c| c.flags & rotor_flags::SAFE_OUTPUT != 0),
        "a rotor command after the silence is not the safe output"
    );
}

/// No PX4 on the domain: the set does not start its run, and says what it
/// looked for (the domain, the topics) and what to check.
#[test]
fn without_px4_the_set_does_not_start_and_says_what_is_missing() {
    if !common::netns::possible() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let config = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/px4.toml");
    let o = in_netns(&format!(
        "{rollo} up --config {config} --without plant --scenario robot-trajectory --duration 2 \
         --prefix px4absent{pid} --out {out} --set px4.discover_within_s=1.0 --set px4.domain_id=7",
        rollo = common::ROLLO,
        config = config.display(),
        pid = std::process::id(),
        out = dir.path().join("set").display(),
    ));
    let err = String::from_utf8_lossy(&o.stderr);
    let px4_log = std::fs::read_to_string(dir.path().join("set/px4.log")).unwrap_or_default();
    assert!(!o.status.success(), "the set ran without PX4: {err}");
    let said = format!("{err}{px4_log}");
    assert!(
        said.contains("PX4 not found on domain 7 within 1 s")
            && said.contains("0 writer(s) of rt/fmu/out/sensor_combined")
            && said.contains("MicroXRCEAgent"),
        "{said}"
    );
    assert!(
        !dir.path().join("set/started").exists(),
        "the run started without PX4"
    );
}

/// A second PX4 driver on a prefix where one runs is refused before it
/// opens DDS, naming the first one's PID: it would feed the chain a second
/// IMU stream and command the same motors.
#[test]
fn a_second_driver_on_a_prefix_is_refused_naming_the_first() {
    if !common::netns::possible() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let prefix = format!("px4twice{}", std::process::id());
    let config = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/px4.toml");
    common::ok(&common::rollo(&[
        "run-file",
        "--config",
        config.to_str().unwrap(),
        "--prefix",
        &prefix,
        "--out",
        dir.path().to_str().unwrap(),
    ]));
    // The first driver's node, as a running driver has it.
    let first = rollo_runtime::ipc::SetNode::new(&prefix, "px4").unwrap();
    let o = in_netns(&format!(
        "{PX4_EXE} --run {}",
        dir.path().join("run.toml").display()
    ));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "a second driver ran: {err}");
    assert!(
        err.contains(&format!(
            "another `px4` (PID {}) runs on prefix `{prefix}`",
            std::process::id()
        )),
        "{err}"
    );
    drop(first);
    // Only iceoryx2's node counter stays (kept per domain).
    for f in rollo_runtime::ipc::leftover_files(&prefix) {
        assert!(f.to_string_lossy().ends_with(".global_mgmt"), "{f:?}");
        std::fs::remove_file(f).unwrap();
    }
}
