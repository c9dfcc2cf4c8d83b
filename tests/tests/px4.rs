// NOT YET WIRED INTO THE BUILD (issue 26, first session): the system test of
// the PX4 driver against tests/px4/fake_px4.py, to go to tests/tests/px4.rs
// with a `px4-under-test` binary once it has compiled and run green. The
// same scenario was run by hand (see the note).

//! The PX4 driver against a stand-in for PX4 on another DDS implementation
//! (PyPI `cyclonedds`, `tests/px4/fake_px4.py`), every DDS participant in a
//! network namespace of this test's own with only loopback up: no DDS
//! packet leaves the machine.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use rollo_interfaces::ImuSample;
use serde_json::Value;

const PX4_EXE: &str = env!("CARGO_BIN_EXE_px4-under-test");
const G: f64 = 9.81;

/// Whether this machine lets us make a network namespace; said loudly when not.
fn netns_possible() -> bool {
    let ok = Command::new("unshare")
        .args(["--net", "--", "sh", "-c", "ip link set lo up"])
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        eprintln!(
            "\n*** SKIPPED: `unshare --net` is not permitted here; the PX4 driver's DDS tests \
             run only inside a network namespace of their own (no DDS packet may leave the machine) ***\n"
        );
    }
    ok
}

/// Runs `script` (sh) in a new network namespace with only loopback up,
/// multicast on and a 224.0.0.0/4 route, so DDS discovery stays inside.
fn in_netns(script: &str) -> Output {
    Command::new("unshare")
        .args(["--net", "--", "sh", "-c"])
        .arg(format!(
            "ip link set lo up && ip link set lo multicast on && ip route add 224.0.0.0/4 dev lo && {script}"
        ))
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
    out: PathBuf,
    fake: Value,
    px4: Value,
    shell: String,
}

/// One set with the PX4 driver and a fake PX4 in one namespace: the set
/// runs `duration` s at `rate_hz`; `ops` is shell run meanwhile (with $ROLLO
/// and $P set).
fn run(name: &str, rate_hz: f64, duration: f64, fake_args: &str, ops: &str) -> Option<Run> {
    if !netns_possible() {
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
    let pythonpath = py
        .path
        .as_ref()
        .map(|p| format!("PYTHONPATH={} ", p.display()))
        .unwrap_or_default();
    let script = format!(
        "ROLLO={rollo} P={prefix}; export ROLLO P; \
         {pythonpath}{py} {fake} --rate-hz {rate_hz} --duration {fd} --centre {cx} {cy} {cz} \
           --record {dir}/fake.json {fake_args} > {dir}/fake.log 2>&1 & FAKE=$!; \
         $ROLLO up --config {config} --without plant --scenario robot-trajectory --duration {duration} \
           --ideal-sensors --prefix $P --out {out} --record {dir}/run.mcap \
           --set period_us={period_us} > {dir}/up.log 2>&1 & UP=$!; \
         {ops}; wait $UP; echo up=$?; wait $FAKE; echo fake=$?",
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
        fake: json(&dir.path().join("fake.json")),
        px4: json(&out.join("px4.json")),
        out,
        dir,
        shell,
    })
}

fn imu_samples(file: &Path) -> Vec<ImuSample> {
    let buf = std::fs::read(file).unwrap();
    mcap::MessageStream::new(&buf)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == "sensors/imu")
        .map(|m| rollo_interfaces::schema::from_cdr::<ImuSample>(&m.data).expect("an ImuSample"))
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
    let ops = "sleep 4; $ROLLO px4 arm --prefix $P; sleep 1.5; $ROLLO px4 offboard --prefix $P";
    let Some(r) = run(
        &format!("{}", rate_hz as u64),
        rate_hz,
        8.0,
        "--malformed 1000",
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
    // The heartbeat: direct actuator control, at 20 Hz while the motors are driven.
    let beats: Vec<f64> = r.fake["heartbeats"]
        .as_array()
        .unwrap()
        .iter()
        .inspect(|b| assert_eq!(b[2].as_bool(), Some(true)))
        .map(|b| b[0].as_f64().unwrap())
        .collect();
    assert!(beats.len() > 60, "{} heartbeats", beats.len());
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
    // The stop: the last commands are NaN, the first within a period of the last driven one.
    let last_driven = motors.iter().rposition(driven).unwrap();
    assert!(
        last_driven + 1 < motors.len(),
        "no disarmed output after the run"
    );
    let gap =
        motors[last_driven + 1][0].as_f64().unwrap() - motors[last_driven][0].as_f64().unwrap();
    eprintln!(
        "rate {rate_hz} Hz: last driven -> disarmed {:.2} ms",
        gap * 1e3
    );
    assert!(
        gap <= period + 1e-3,
        "disarmed {gap} s after the last driven command"
    );
    assert!(!driven(motors.last().unwrap()));
    // IMU samples reached the set in the shell's frame (FRD -> FLU), at
    // their own times; none of the malformed, foreign-domain or
    // foreign-namespace samples (gyro x 7.25 rad/s) did.
    let imu = imu_samples(&r.dir.path().join("run.mcap"));
    let sent = r.fake["sent_imu"].as_u64().unwrap();
    assert!(
        imu.len() as f64 > 0.9 * sent as f64,
        "{} of {sent} samples",
        imu.len()
    );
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
    let refused = |k: &str| r.px4["counters"][k].as_u64().unwrap();
    // Six bad kinds plus another layout, 1000 each (best-effort: a few may be lost).
    let total = refused("refused_malformed")
        + refused("refused_non_finite")
        + refused("refused_out_of_range")
        + refused("refused_stale")
        + refused("refused_out_of_order");
    assert!((6500..=7000).contains(&total), "{}", r.px4["counters"]);
    assert!(refused("refused_malformed") >= 900, "{}", r.px4["counters"]);
    assert_eq!(
        refused("imu_samples") as usize,
        imu.len(),
        "every IMU sample the driver took is in the recording"
    );
    let _ = &r.out;
}

#[test]
#[ignore = "not yet run green end to end (first session of issue 26); run with --ignored"]
fn the_driver_against_a_fake_px4_at_250_hz() {
    check_driver_against_fake(250.0);
}

#[test]
#[ignore = "not yet run green end to end (first session of issue 26); run with --ignored"]
fn the_driver_against_a_fake_px4_at_1_khz() {
    check_driver_against_fake(1000.0);
}

/// A PX4 that goes silent: within three periods the motors get NaN and the
/// heartbeat stops, and the set holds.
#[test]
#[ignore = "not yet run green end to end (first session of issue 26); run with --ignored"]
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
    assert!(r.px4["counters"]["disarms"].as_u64().unwrap() >= 1);
}
