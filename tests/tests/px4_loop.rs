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
use rollo_runtime::counts::{ControllerCounts, EstimatorCounts, PlantCounts, Px4Counts};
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

/// Kills its child when dropped, so that a failing test leaves no plant
/// ticking behind it.
struct Reaped(Child);

impl Drop for Reaped {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn terminate(child: &mut Child) {
    let _ = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status();
    let status = child.wait().unwrap();
    assert!(status.success(), "{status}");
}

/// How one attempt went.
struct Attempt {
    /// The largest difference of centre and contact point over the whole
    /// run (m).
    worst: f64,
    /// The largest difference of the centre's estimates over the first
    /// second (m), and of the attitude's (quaternion components).
    centre: f64,
    attitude: f64,
    /// How many estimates of the first second were compared (found in both
    /// runs at the same sample time), and how many the direct run has.
    compared: usize,
    in_direct: usize,
    /// Commands later than the plant's wait, stalls, holds for a late
    /// estimate and terrain fallbacks, in either run: the machine's, and
    /// with them a run is not paced.
    unpaced: u64,
    /// Samples and fixes the link sent that the driver did not pass on (best
    /// effort drops them when a reader stalls, the driver refuses them
    /// stale after one): such a run had other inputs.
    lost: u64,
    /// What it printed.
    summary: String,
}

/// The circle through DDS against the same run without it, both with the
/// plant paced (`plant.command_wait_us`: each step takes the command
/// answering its sample, however late within 3.9 ms), on a core of its
/// own, with every terrain jet of the controller asked and waited for
/// (`terrain_query = "exact"`: a predicted jet is whichever answer came
/// first), so that the runs differ only by what the DDS path does to
/// values and times. Two runs without DDS are then the same to the bit.
///
/// What is asserted:
/// - the estimates of the first second agree within 1 mm and 1e-3
///   (measured 0.23 µm and 1.2e-7: PX4's float32 fields);
/// - the circle within 1 cm over all 8 s. Measured 0.9, 1.1, 2.0, 4.7,
///   5.8, 6.0 and 10.6 mm in seven runs. What is left is the sample
///   times' rounding: each run's clock offset (110–280 µs, constant in a
///   run) rounds `sample_time_s` differently in the last bit, and this
///   saturating scenario grows a 1e-16 difference to millimetres by 8 s
///   (two runs through DDS differ from each other from 8 ms on). An
///   attempt over 1 cm is therefore tried again, twice at most. The
///   defects this test found: a governor envelope with holes where a
///   terrain answer was late (1.15 m whenever one run had a hole the other
///   had not; asserted absent below), and a clock map that stepped its
///   offset when the window's fastest sample left it (185 µm in the first
///   second's estimates, asserted within 1 mm above; its own unit tests
///   guard the steps, which a quiet machine may not provoke here).
///
/// An attempt with commands later than the wait, stalls, holds for a late
/// estimate, terrain fallbacks, or samples and fixes that best effort
/// dropped on a stalled reader (the machine's) is tried again likewise; one
/// without them must have an estimate through DDS for at least 95 % of the
/// direct run's in the first second (all 84 in every local run).
#[test]
fn the_papers_circle_through_dds_follows_the_same_run_without_it() {
    if !common::netns::possible() {
        return;
    }
    let Some(py) = common::python::with_packages(&[("cyclonedds==11.0.1", "cyclonedds")]) else {
        return;
    };
    let (mut unpaced, mut apart) = (Vec::new(), Vec::new());
    for n in 0..3 {
        let a = attempt(&py, n);
        eprintln!("{}", a.summary);
        if a.unpaced > 0 || a.lost > 0 {
            unpaced.push((a.unpaced, a.lost));
            continue;
        }
        assert!(
            a.compared * 20 >= a.in_direct * 19,
            "only {} of the direct run's {} estimates of the first second have one \
             through DDS at the same sample time",
            a.compared,
            a.in_direct
        );
        assert!(
            a.centre < 1e-3 && a.attitude < 1e-3,
            "the estimates through DDS are {} m and {} from the run without it",
            a.centre,
            a.attitude
        );
        if a.worst < 0.01 {
            return;
        }
        apart.push(a.worst);
    }
    assert!(
        apart.is_empty(),
        "the circle through DDS is {apart:?} m from the run without it in every paced attempt"
    );
    // Not a property of the link: the machine stalled the plant's side in
    // every attempt, and a run with a held command is not comparable.
    eprintln!(
        "NOT CHECKED: every attempt had commands later than the plant's wait, stalls, holds, \
         or samples lost on a stalled reader ((ticks + holds + fallbacks, samples) {unpaced:?}): this machine did \
         not run the loop paced"
    );
}

fn attempt(py: &common::python::Python, n: u32) -> Attempt {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let pid = format!("{}n{n}", std::process::id());
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let px4_toml = root.join("../deploy/px4.toml");
    let common_args = [
        "--scenario",
        "robot-trajectory",
        "--duration",
        "8",
        "--set",
        "controller.estimate_deadline_us=3500",
        "--set",
        "plant.command_wait_us=3900",
        "--set",
        "processes.plant.core=0",
        "--set",
        "processes.plant.priority=60",
        "--set",
        "controller.terrain_query=exact",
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
    let (plant, _plant_out) = spawn_ready(plant_cmd, "READY plant", &d.join("plant.log"));
    let mut plant = Reaped(plant);
    // The robot's side under SCHED_FIFO where the machine permits it (the
    // set's processes are, by their deployment), as a flight controller's
    // sensor path runs at its own rate whatever the companion does.
    let fifo = Command::new("chrt")
        .args(["-f", "1", "true"])
        .status()
        .is_ok_and(|s| s.success());
    let mut link_cmd = Command::new(if fifo { "chrt" } else { LINK_EXE });
    if fifo {
        link_cmd.args(["-f", "55", LINK_EXE]);
    }
    link_cmd.args(["--prefix", &run.prefix, "--dir"]);
    link_cmd.arg(d).arg("--out").arg(d.join("link.json"));
    let (link, _link_out) = spawn_ready(link_cmd, "READY", &d.join("link.log"));
    let mut link = Reaped(link);

    // The fake PX4 and the set with the driver, in a namespace of their own.
    let dds = d.join("dds");
    let motors = MOTORS.map(|m| m.to_string()).join(" ");
    let pythonpath = py.shell_env();
    let script = format!(
        "{pythonpath}{chrt}{py} {fake} --plant-link {d} --armed --duration 60 --motors {motors} \
           --thrust-curve 4.8 1.2 --record {d}/fake.json > {d}/fake.log 2>&1 & FAKE=$!; \
         {rollo} up --config {config} --without plant {args} --prefix loopp{pid} --out {dds} \
           --set px4.link_latency_us=0 --set 'px4.motors=[{table}]' \
           --set 'px4.thrust_curves=[{{ kind = \"quadratic\", a = 4.8, b = 1.2 }}]' \
           > {d}/up.log 2>&1; echo up=$?; kill -TERM $FAKE; wait $FAKE; echo fake=$?",
        py = py.exe.display(),
        chrt = if fifo { "chrt -f 50 " } else { "" },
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
    writeln!(plant.0.stdin.as_mut().unwrap(), "START {epoch}").unwrap();
    let o = set.wait_with_output().unwrap();
    let shell = String::from_utf8_lossy(&o.stdout);
    terminate(&mut plant.0);
    terminate(&mut link.0);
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
    assert!(
        shell.contains("up=0") && shell.contains("fake=0"),
        "{shell}\n--- up.log\n{}\n--- fake.log\n{}\n--- px4.log\n{}",
        log("up.log"),
        log("fake.log"),
        log("dds/px4.log")
    );

    // The circle through DDS against the run without it: the largest
    // difference of centre and contact point over the first half (4 s,
    // printed), and over all of it.
    let (a, b) = (
        rows(&direct.join("trajectory.csv")),
        rows(&plant_out.join("trajectory.csv")),
    );
    assert_eq!(a.len(), b.len(), "the same steps");
    let (mut half, mut worst) = (0.0f64, 0.0f64);
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x[0], y[0], "the same sample times");
        let d = (1..7).map(|i| (x[i] - y[i]).abs()).fold(0.0, f64::max);
        worst = worst.max(d);
        if x[0] <= 4.0 {
            half = half.max(d);
        }
    }
    // The estimates of the same samples over the first second, before the
    // scenario has amplified anything: centre (m) and attitude (quaternion
    // components, either sign).
    let (ea, eb) = (
        rows(&direct.join("estimates.csv")),
        rows(&dds.join("estimates.csv")),
    );
    let (mut centre, mut attitude, mut compared) = (0.0f64, 0.0f64, 0);
    for x in ea.iter().filter(|x| x[0] < 1.0) {
        let Some(y) = eb.iter().find(|y| (y[0] - x[0]).abs() < 2e-3) else {
            continue;
        };
        compared += 1;
        centre = (1..4).map(|i| (x[i] - y[i]).abs()).fold(centre, f64::max);
        let q = |sign: f64| {
            (4..8)
                .map(|i| (x[i] - sign * y[i]).abs())
                .fold(0.0, f64::max)
        };
        attitude = attitude.max(q(1.0).min(q(-1.0)));
    }
    // How many of each run's estimates fall in the first second: a DDS
    // run short of them lost samples (best effort drops what a stalled
    // reader's socket cannot hold), one with as many but few compared has
    // its times off.
    let first = |e: &[Vec<f64>]| e.iter().filter(|x| x[0] < 1.0).count();
    let (in_direct, in_dds) = (first(&ea), first(&eb));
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
    // What makes a run other than paced: ticks (commands later than the
    // wait, stalls) at the plant, holds for a late estimate and terrain
    // fallbacks at the controller, in either run.
    let ticks: u64 = [&direct, &plant_out]
        .iter()
        .map(|dir| {
            let r: PlantCounts = ServiceResult::read_counts(dir).unwrap();
            r.late_rotor_commands + r.stalled_ticks_caught_up
        })
        .sum();
    let (mut holds, mut fallbacks) = (0, 0);
    for dir in [&direct, &dds] {
        let c: ControllerCounts = ServiceResult::read_counts(dir).unwrap();
        // Every jet of the governor's envelope was waited for: a run with
        // holes in it slows the path where they are (as most real-time
        // runs did, before).
        assert_eq!(c.governor_envelope_missing_jets, 0, "{}", dir.display());
        holds += c.estimate_deadline_holds;
        fallbacks += c.terrain_fallbacks;
    }
    let unpaced = ticks + holds + fallbacks;
    // Samples and fixes the link carried that the driver did not pass on:
    // PX4's writers are best effort, and a reader stalled past its socket's
    // buffer loses what came meanwhile; and the driver refuses what comes
    // stale after a stall. A run without them is not the direct run's.
    let carried = |k: &str| link[k].as_u64().unwrap();
    let px4_counts: Px4Counts = px4.counts();
    let lost = carried("samples").saturating_sub(px4_counts.imu_samples)
        + carried("fixes").saturating_sub(px4_counts.fixes);
    let est: EstimatorCounts = ServiceResult::read_counts(&dds).unwrap();
    let async_fixes = est.async_fixes_fused;
    let waiting = est.samples_before_first_fix;
    let refused: Vec<String> = px4
        .counters
        .iter()
        .filter(|(k, v)| k.starts_with("refused_") && *k != "refused_before_run" && **v > 0)
        .map(|(k, v)| format!("{} {v}", &k["refused_".len()..]))
        .collect();
    let summary = format!(
        "closed loop through DDS: position difference {:.3} mm over the first 4 s, {:.2} mm over 8 s; \
         estimates of the first second {:.2} µm, {attitude:.1e} (quaternion); sample to motor p50 {p50:.0} µs, \
         p99 {p99:.0} µs through DDS against p50 {:.0} µs, p99 {:.0} µs in the set alone (added p50 {:.0} µs, \
         p99 {:.0} µs); driver CPU {:.1} % of a core; late or stalled ticks {ticks}, holds {holds}, terrain fallbacks {fallbacks}; samples and fixes not passed on {lost}; \
         samples before the first fix {waiting}; fixes fused from history {async_fixes}, \
         refused in the run {refused:?}; estimates of the first second compared {compared} \
         (direct {in_direct}, DDS {in_dds}); link {link}",
        half * 1e3,
        worst * 1e3,
        centre * 1e6,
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
    Attempt {
        worst,
        centre,
        attitude,
        compared,
        in_direct,
        unpaced,
        lost,
        summary,
    }
}
