//! The closed loop through DDS: our plant's samples go out as PX4's
//! `sensor_combined` and `vehicle_odometry` through a fake PX4 on another
//! DDS implementation (PyPI `cyclonedds`, `tests/px4/fake_px4.py
//! --plant-link`), the set with the PX4 driver closes the loop, and the
//! `actuator_motors` the fake receives drive the plant (`plant-link`
//! carries samples and thrusts between the plant's own prefix and the
//! fake). The paper's circle on the robot preset, in real time, against
//! the same run with the plant in the set.

mod common;

use std::io::{BufRead, BufReader, Write};
use std::path::Path;
use std::process::{Child, Command, Stdio};

use rollo_runtime::config::RunConfig;
use rollo_runtime::results::ServiceResult;
use serde_json::Value;

const PX4_EXE: &str = env!("CARGO_BIN_EXE_px4-under-test");
const LINK_EXE: &str = env!("CARGO_BIN_EXE_plant-link");
/// PX4's motor of MODEL.md's rotor 0..5: not the identity, so that a
/// wrong order anywhere drives the wrong rotors.
const MOTORS: [u8; 6] = [3, 1, 2, 6, 4, 5];

fn rows(path: &Path) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect()
}

/// Spawns `c` (its errors to `log`) and waits for its first line of
/// output to start with `ready`.
fn spawn_ready(
    mut c: Command,
    ready: &str,
    log: &Path,
) -> (Child, BufReader<std::process::ChildStdout>) {
    let mut child = c
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(std::fs::File::create(log).unwrap())
        .spawn()
        .unwrap();
    let mut out = BufReader::new(child.stdout.take().unwrap());
    let mut line = String::new();
    out.read_line(&mut line).unwrap();
    assert!(line.starts_with(ready), "expected {ready}, got `{line}`");
    (child, out)
}

fn terminate(child: &mut Child) {
    let _ = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status();
    let status = child.wait().unwrap();
    assert!(status.success(), "{status}");
}

/// Not yet met, so not in the test command: through the Python fake the
/// circle ends 15–160 mm (once 2.8 m) from the run without DDS, where two
/// runs without it agree to 2 mm (and once differed by 2.8 m: this
/// saturating scenario in real time on 2 shared cores is not reproducible
/// to 1 cm run to run). The fake adds 1.2 ms at the median and 3–10 ms at
/// p99 from sample to motor and 8 % of the commands come after the plant's
/// next tick. Run it with `--ignored`.
#[test]
#[ignore = "blocked: the 1 cm agreement is not met yet (see the doc comment)"]
fn the_papers_circle_through_dds_follows_the_same_run_without_it() {
    if !common::netns::possible() {
        return;
    }
    let Some(py) = common::python::with_packages(&[("cyclonedds==11.0.1", "cyclonedds")]) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let pid = std::process::id();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let px4_toml = root.join("../deploy/px4.toml");
    let common_args = [
        "--scenario",
        "robot-trajectory",
        "--ideal-sensors",
        "--duration",
        "8",
        "--set",
        "controller.estimate_deadline_us=3500",
    ];

    // The same deployment with the plant in the set: px4.toml without [px4].
    let mut deployment: toml::Table = std::fs::read_to_string(&px4_toml).unwrap().parse().unwrap();
    deployment.remove("px4");
    let direct_toml = d.join("direct.toml");
    std::fs::write(&direct_toml, toml::to_string(&deployment).unwrap()).unwrap();
    let direct = d.join("direct");
    let direct_prefix = format!("loopd{pid}");
    common::ok(&common::rollo(
        &[
            &["up", "--config", direct_toml.to_str().unwrap()][..],
            &common_args,
            &[
                "--prefix",
                &direct_prefix,
                "--out",
                direct.to_str().unwrap(),
            ],
        ]
        .concat(),
    ));

    // The plant alone on its own prefix, from the direct run's run file,
    // waiting for the DDS run's epoch; and its link to the fake PX4.
    let plant_out = d.join("plant");
    std::fs::create_dir_all(&plant_out).unwrap();
    let mut run = RunConfig::load(&direct.join("run.toml")).unwrap();
    run.prefix = format!("loopq{pid}");
    run.out_dir = plant_out.clone();
    run.save(&plant_out.join("run.toml")).unwrap();
    let mut plant_cmd = Command::new(common::ROLLO);
    plant_cmd.args(["service", "plant", "--run"]);
    plant_cmd.arg(plant_out.join("run.toml"));
    let (mut plant, _plant_out) = spawn_ready(plant_cmd, "READY plant", &d.join("plant.log"));
    let mut link_cmd = Command::new(LINK_EXE);
    link_cmd.args(["--prefix", &run.prefix, "--dir"]);
    link_cmd.arg(d).arg("--out").arg(d.join("link.json"));
    let (mut link, _link_out) = spawn_ready(link_cmd, "READY", &d.join("link.log"));

    // The fake PX4 and the set with the driver, in a namespace of their own.
    let dds = d.join("dds");
    let motors = MOTORS.map(|m| m.to_string()).join(" ");
    let pythonpath = py.shell_env();
    let script = format!(
        "{pythonpath}{py} {fake} --plant-link {d} --armed --duration 60 --motors {motors} \
           --thrust-curve 4.8 1.2 --record {d}/fake.json > {d}/fake.log 2>&1 & FAKE=$!; \
         {rollo} up --config {config} --without plant {args} --prefix loopp{pid} --out {dds} \
           --set px4.link_latency_us=0 --set 'px4.motors=[{table}]' \
           --set 'px4.thrust_curves=[{{ kind = \"quadratic\", a = 4.8, b = 1.2 }}]' \
           > {d}/up.log 2>&1; echo up=$?; kill -TERM $FAKE; wait $FAKE; echo fake=$?",
        py = py.exe.display(),
        fake = root.join("px4/fake_px4.py").display(),
        d = d.display(),
        rollo = common::ROLLO,
        config = px4_toml.display(),
        args = common_args.join(" "),
        dds = dds.display(),
        table = MOTORS.map(|m| m.to_string()).join(", "),
    );
    let set = common::netns::command(&script)
        .env("ROLLO_PX4", PX4_EXE)
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    // The plant starts at the set's epoch, as the robot is there when the
    // set starts (`started` is written before the epoch, 50 ms after START).
    let started = dds.join("started");
    let t0 = std::time::Instant::now();
    let epoch: u64 = loop {
        if let Ok(s) = std::fs::read_to_string(&started)
            && let Ok(e) = s.trim().parse()
        {
            break e;
        }
        assert!(
            t0.elapsed().as_secs() < 40,
            "the set did not start: {}",
            std::fs::read_to_string(d.join("dds/px4.log")).unwrap_or_default()
        );
        std::thread::sleep(std::time::Duration::from_millis(1));
    };
    // The fake PX4's at-rest samples (which taught the driver PX4's clock
    // before the run) end before the epoch; the plant's begin at it.
    std::fs::write(d.join("epoch"), epoch.to_string()).unwrap();
    writeln!(plant.stdin.as_mut().unwrap(), "START {epoch}").unwrap();
    let o = set.wait_with_output().unwrap();
    let shell = String::from_utf8_lossy(&o.stdout);
    terminate(&mut plant);
    terminate(&mut link);
    // What a launcher does at the end of its set, for the plant's prefix.
    let _ = rollo_runtime::ipc::cleanup_dead_nodes(&run.prefix);
    for f in rollo_runtime::ipc::leftover_files(&run.prefix) {
        let _ = std::fs::remove_file(f);
    }
    assert_eq!(
        rollo_runtime::ipc::leftover_files(&run.prefix),
        Vec::<std::path::PathBuf>::new()
    );
    let log = |f: &str| std::fs::read_to_string(d.join(f)).unwrap_or_default();
    eprintln!(
        "--- plant.log\n{}--- link.log\n{}",
        log("plant.log"),
        log("link.log")
    );
    assert!(
        shell.contains("up=0") && shell.contains("fake=0"),
        "{shell}\n--- up.log\n{}\n--- fake.log\n{}\n--- px4.log\n{}",
        log("up.log"),
        log("fake.log"),
        log("dds/px4.log")
    );

    // The circle through DDS follows the run without it within 1 cm.
    let (a, b) = (
        rows(&direct.join("trajectory.csv")),
        rows(&plant_out.join("trajectory.csv")),
    );
    assert_eq!(a.len(), b.len(), "the same steps");
    let mut worst = 0.0f64;
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x[0], y[0], "the same sample times");
        worst = (1..7).map(|i| (x[i] - y[i]).abs()).fold(worst, f64::max);
    }
    // What it cost: the sample-to-motor latency at the plant through DDS
    // (the plant's sample time to its thrusts' arrival) against the set's
    // own end to end without DDS, and the driver's CPU.
    let link: Value = serde_json::from_str(&log("link.json")).unwrap();
    let direct_e2e = ServiceResult::read(&direct, "allocator")
        .unwrap()
        .latency("end_to_end")
        .summary();
    let px4 = ServiceResult::read(&dds, "px4").unwrap();
    let (p50, p99) = (
        link["sample_to_motor_us"]["p50"].as_f64().unwrap(),
        link["sample_to_motor_us"]["p99"].as_f64().unwrap(),
    );
    eprintln!(
        "closed loop through DDS: worst position difference {:.2} mm; sample to motor p50 {p50:.0} µs, \
         p99 {p99:.0} µs through DDS against p50 {:.0} µs, p99 {:.0} µs in the set alone (added p50 {:.0} µs, \
         p99 {:.0} µs); driver CPU {:.1} % of a core; link {link}",
        worst * 1e3,
        direct_e2e.p50_us,
        direct_e2e.p99_us,
        p50 - direct_e2e.p50_us,
        p99 - direct_e2e.p99_us,
        px4.cpu_percent_of_one_core()
    );
    let steps = run.duration_s / run.period_s();
    assert!(
        link["commands"].as_u64().unwrap() as f64 > 0.95 * steps,
        "thrusts for too few of the plant's {steps} steps: {link}"
    );
    assert!(
        worst < 0.01,
        "the circle through DDS is {worst} m from the run without it"
    );
}
