//! The estimator as a plug-in: a Python replacement on iceoryx2 from PyPI,
//! a hot swap while the set runs, and two estimators at once. Each set runs
//! under its own prefix; the estimators are started by the test, outside the
//! launcher (`rollo up --without estimator`).

use rollo_runtime::counts::{ControllerCounts, EstimatorCounts};
use rollo_runtime::results::ServiceResult;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

mod common;
use common::{ROLLO, ok};

/// The real-time tests take this exclusively (they count cycles, and three
/// sets on two cores would make them count the contention), the lockstep
/// test shares it.
static CORES: std::sync::RwLock<()> = std::sync::RwLock::new(());

fn prefix(test: &str) -> String {
    format!("e{}{test}", std::process::id())
}

fn start_set(args: &[&str], out: &Path) -> Child {
    Command::new(ROLLO)
        .args([
            "up",
            "--without",
            "estimator",
            "--out",
            out.to_str().unwrap(),
        ])
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn wait_for(path: &Path) {
    common::wait_for_file(path, Duration::from_secs(20));
    std::thread::sleep(Duration::from_millis(50));
}

/// A copy of the run file with another estimator identity.
fn run_file_with_id(run: &Path, id: u32, dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(run).unwrap();
    assert!(text.contains("estimator_id = 1"));
    let p = dir.join(format!("run-{id}.toml"));
    std::fs::write(
        &p,
        text.replace("estimator_id = 1", &format!("estimator_id = {id}")),
    )
    .unwrap();
    p
}

fn rust_estimator(run: &Path) -> Child {
    Command::new(ROLLO)
        .args(["service", "estimator", "--run", run.to_str().unwrap()])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap()
}

fn finish(set: Child, out: &Path) -> String {
    let o = set.wait_with_output().unwrap();
    let text = format!(
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    if !o.status.success() {
        // The services' logs go with the tempdir: show them here.
        let mut logs = String::new();
        for e in std::fs::read_dir(out).into_iter().flatten().flatten() {
            if e.path().extension().is_some_and(|x| x == "log") {
                let body = std::fs::read_to_string(e.path()).unwrap_or_default();
                let tail: Vec<&str> = body.lines().rev().take(20).collect();
                logs += &format!("--- {}:\n", e.path().display());
                for l in tail.into_iter().rev() {
                    logs += l;
                    logs += "\n";
                }
            }
        }
        panic!("rollo up failed:\n{text}\n{logs}");
    }
    text
}

fn stop(mut c: Child) {
    // SAFETY-free: ask politely with SIGTERM through `kill`, then reap.
    let _ = Command::new("kill")
        .args(["-TERM", &c.id().to_string()])
        .status();
    let _ = c.wait();
}

fn counters(out: &Path) -> ControllerCounts {
    ServiceResult::read_counts(out).unwrap()
}

/// `rollo up --without estimator` plus the Python estimator runs the set
/// (lockstep: every step waits for the Python estimate): the controller
/// listened to estimator 2 only and the sphere tracks the circle.
#[test]
fn a_python_estimator_takes_the_estimators_place() {
    // Beside this file's other lockstep sets (it once stalled there: issue
    // 29; the contention test below is the check of that).
    let _cores = CORES.read().unwrap_or_else(|e| e.into_inner());
    let Some(python) = common::python::with_packages(&[("iceoryx2==0.10.0", "iceoryx2")]) else {
        return;
    };
    python_estimator_run(&python, "py");
}

/// The Python estimator's lockstep set beside four other lockstep sets
/// (once, here, it stalled every time: the others' FIFO plants starved its
/// chain, and its command then came older than a second and was refused).
/// `ROLLO_CONTENTION_RUNS` runs (default 2; the check is 10) in a
/// row, each to its end.
#[test]
fn a_python_estimator_beside_four_other_lockstep_sets() {
    let _cores = CORES.write().unwrap_or_else(|e| e.into_inner());
    let Some(python) = common::python::with_packages(&[("iceoryx2==0.10.0", "iceoryx2")]) else {
        return;
    };
    let runs: usize = std::env::var("ROLLO_CONTENTION_RUNS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2);
    let dir = tempfile::tempdir().unwrap();
    let others: Vec<Child> = (0..4)
        .map(|i| {
            Command::new(ROLLO)
                .args(["up", "--lockstep", "--duration", "600", "--prefix"])
                .arg(prefix(&format!("busy{i}")))
                .arg("--out")
                .arg(dir.path().join(format!("busy{i}")))
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .unwrap()
        })
        .collect();
    for i in 0..4 {
        wait_for(&dir.path().join(format!("busy{i}")).join("started"));
    }
    for k in 0..runs {
        eprintln!("run {} of {runs} beside four lockstep sets", k + 1);
        python_estimator_run(&python, &format!("crowd{k}"));
    }
    for c in others {
        stop(c);
    }
}

/// One lockstep set of 3 s with the Python estimator in the estimator's
/// place, checked: every step answered, the estimator's SIGTERM stop, the
/// tracking.
fn python_estimator_run(python: &common::python::Python, tag: &str) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join(tag);
    let p = prefix(tag);
    let set = start_set(&["--lockstep", "--duration", "3", "--prefix", &p], &out);
    // Once the set has started (its services made, with the set's limits:
    // one the estimator made first, with its own, the plant could not open).
    wait_for(&out.join("started"));
    let script =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../estimators/python/rollo_estimator.py");
    let py = python
        .command()
        .arg(&script)
        .arg(out.join("run.toml"))
        .args(["--id", "2"])
        .stdout(Stdio::piped())
        .stderr(std::fs::File::create(out.join("python-estimator.log")).unwrap())
        .spawn()
        .unwrap();
    finish(set, &out);
    // SIGTERM ends it at once (its wait on the IMU event has no timeout:
    // the signal interrupts it), cleanly, saying how many it published.
    let _ = Command::new("kill")
        .args(["-TERM", &py.id().to_string()])
        .status();
    let asked = std::time::Instant::now();
    let mut py = py;
    let status = loop {
        if let Some(s) = py.try_wait().unwrap() {
            break s;
        }
        if asked.elapsed() > Duration::from_secs(10) {
            let _ = py.kill();
            panic!("the Python estimator did not stop within 10 s of SIGTERM");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut said = String::new();
    std::io::Read::read_to_string(&mut py.stdout.take().unwrap(), &mut said).unwrap();
    let log = std::fs::read_to_string(out.join("python-estimator.log")).unwrap_or_default();
    assert!(
        status.success(),
        "the Python estimator: {status}\n{said}\n{log}"
    );
    let published: u64 = said
        .split("published ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no count in {said:?}"));
    let c = counters(&out);
    // Every step's sample answered, those before the first fix too (the
    // lockstep chain waits for each: one unanswered would stop the run).
    assert!(
        published >= c.cycles,
        "{published} estimates for {} cycles",
        c.cycles
    );
    assert_eq!(c.active_estimator_id, 2);
    assert_eq!(c.conflicting_estimates, 0);
    assert!(c.cycles >= 3000, "every step ran: {}", c.cycles);
    let report: serde_json::Value = common::run::report(&out);
    let after = report["tracking"]["max_error_after_settle"]
        .as_f64()
        .unwrap();
    assert!(
        after < 0.2,
        "tracking with the Python estimator: max error after settling {after} m"
    );
}

/// Stopping the running estimator and starting another while the set runs:
/// the controller holds through the gap, reports it in cycles, and resumes on
/// the new one's 20th estimate in a row (the staleness bound): never sooner
/// than 19 sample periods after its first. Exactly 19 when the new process
/// answers every sample; one that starts on a loaded machine and does not
/// answer some of its first samples separately has its 20th estimate in a
/// row a few periods later (CI, twice: 22, and 26 of a bound of 21 before
/// it was counted in samples). The exact rule, in estimates and in
/// sample time, is `rollo-control`'s `EstimatorLock` unit tests', which
/// feed it consecutive and late estimates deterministically; here both
/// figures are printed.
#[test]
fn hot_swap_of_the_estimator_while_the_set_runs() {
    let _cores = CORES.write().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("swap");
    let p = prefix("swap");
    let set = start_set(&["--duration", "5", "--prefix", &p], &out);
    wait_for(&out.join("run.toml"));
    let first = rust_estimator(&out.join("run.toml"));
    std::thread::sleep(Duration::from_millis(1800));
    let mut first = first;
    first.kill().unwrap(); // kill -9: no goodbye
    first.wait().unwrap();
    std::thread::sleep(Duration::from_millis(500));
    let second = rust_estimator(&run_file_with_id(&out.join("run.toml"), 7, dir.path()));
    finish(set, &out);
    stop(second);
    let c = counters(&out);
    assert_eq!(c.estimator_switches, 1, "{c:?}");
    assert_eq!(c.active_estimator_id, 7);
    let gap = c.last_gap_cycles;
    assert!(
        (400..3000).contains(&gap),
        "gap of {gap} cycles for a ~500 ms swap"
    );
    assert!(c.holds_stale_estimate > 300, "held through the gap: {c:?}");
    let recovery = c.max_recovery_cycles;
    let samples = c.max_recovery_samples;
    eprintln!("hot swap: gap {gap} cycles, recovery {recovery} cycles, {samples} sample periods");
    assert!(
        samples >= 19,
        "resumed {samples} sample periods after the new estimator's first estimate: before its 20th"
    );
}

/// Two estimators publishing at once are detected and reported, not mixed:
/// the controller listens to the first and counts the other's estimates.
#[test]
fn two_estimators_at_once_are_reported_not_mixed() {
    let _cores = CORES.write().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("two");
    let p = prefix("two");
    let set = start_set(&["--duration", "3", "--prefix", &p], &out);
    wait_for(&out.join("run.toml"));
    let a = rust_estimator(&out.join("run.toml"));
    std::thread::sleep(Duration::from_millis(300));
    let b = rust_estimator(&run_file_with_id(&out.join("run.toml"), 3, dir.path()));
    finish(set, &out);
    stop(a);
    stop(b);
    let c = counters(&out);
    assert_eq!(c.estimator_switches, 0, "{c:?}");
    assert_eq!(c.active_estimator_id, 1);
    assert!(c.conflicting_estimates > 1000, "{c:?}");
}

fn lockstep_report(scenario: &str, ideal: bool, dir: &Path) -> serde_json::Value {
    let _cores = CORES.read().unwrap_or_else(|e| e.into_inner());
    let tag = if ideal { "ideal" } else { "mems" };
    let out = dir.join(format!("{scenario}-{tag}"));
    let p = prefix(&format!("{}{tag}", scenario.replace('-', "")));
    let mut args = vec![
        "up",
        "--lockstep",
        "--scenario",
        scenario,
        "--prefix",
        &p,
        "--out",
        out.to_str().unwrap(),
    ];
    if ideal {
        args.push("--ideal-sensors");
    }
    ok(&Command::new(ROLLO).args(&args).output().unwrap());
    common::run::report(&out)
}

/// The Kalman filter in the loop, on the default MEMS sensors (both paper
/// scenarios, lockstep so the noise is the same on every machine): its pose
/// errors against the truth are below the fixes' own (1 cm, 0.01 rad), and
/// the steady tracking error exceeds the noiseless run's by less than the
/// estimate's error in the tracked quantity — the loop tracks the estimate,
/// so the truth can be off by at most that much more.
#[test]
fn the_kalman_filter_in_the_loop_tracks_as_the_noiseless_run_plus_its_error() {
    let dir = tempfile::tempdir().unwrap();
    for (scenario, tracked_error) in [
        ("paper-angular-velocity", "omega_rms_radps"),
        ("paper-trajectory", "centre_rms_m"),
    ] {
        let ideal = lockstep_report(scenario, true, dir.path());
        let mems = lockstep_report(scenario, false, dir.path());
        let est = &mems["estimation"];
        let centre = est["centre_rms_m"].as_f64().unwrap();
        let orientation = est["orientation_rms_rad"].as_f64().unwrap();
        assert!(centre < 0.01, "{scenario}: centre rms {centre} m");
        assert!(
            orientation < 0.01,
            "{scenario}: orientation rms {orientation} rad"
        );
        let steady = |r: &serde_json::Value| {
            r["tracking"]["rms_error_after_settle"]
                .as_f64()
                .unwrap_or_else(|| panic!("{scenario}: never settled: {}", r["tracking"]))
        };
        let (e_ideal, e_mems) = (steady(&ideal), steady(&mems));
        let bound = e_ideal + est[tracked_error].as_f64().unwrap();
        assert!(
            e_mems <= bound,
            "{scenario}: steady tracking rms {e_mems} with noise, {e_ideal} without, bound {bound}"
        );
        let out = mems["out_dir"].as_str().unwrap();
        let c: EstimatorCounts = ServiceResult::read_counts(Path::new(out)).unwrap();
        assert_eq!(c.update_failures, 0, "{c:?}");
        assert!(c.terrain_exact_queries.unwrap() > 0, "{c:?}");
        assert!(c.accel_fused.unwrap() > 0, "{c:?}");
    }
}

/// The Python tools, run by a Python without their package (`-S`: no
/// site-packages), say which package and how to run them with it, instead
/// of a raw `ModuleNotFoundError`.
#[test]
fn python_tools_without_their_package_say_what_to_install() {
    if Command::new("python3").arg("--version").output().is_err() {
        eprintln!("\n*** SKIPPED: no `python3` on this machine ***\n");
        return;
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    for (script, args, package) in [
        (
            "estimators/python/rollo_estimator.py",
            &["run.toml"][..],
            "iceoryx2==0.10.0",
        ),
        ("examples/ground_station.py", &[][..], "eclipse-zenoh"),
    ] {
        let o = Command::new("python3")
            .arg("-S")
            .arg(root.join(script))
            .args(args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{script}: {err}");
        assert!(!err.contains("Traceback"), "{script}: {err}");
        assert!(
            err.contains(package) && err.contains("pip install") && err.contains("uv run"),
            "{script}: {err}"
        );
    }
}
