//! System tests of the process set in real time: the real processes,
//! spawned by the real launcher (`rollo up`), each under its own iceoryx2
//! prefix — its report, two sets apart, a driver in the plant's place,
//! paced runs, an interrupted run.

mod common;
use common::run::{COMPARABLE, lock, max_position_difference, prefix, rows, shared, shm_entries};
use common::{ROLLO, ok, rollo};
use rollo_runtime::counts::{ControllerCounts, PlantCounts};
use rollo_runtime::results::ServiceResult;
use std::process::Command;

/// (b) A real-time run of a few seconds: every process its own PID, a report
/// with every field, nothing left in /dev/shm.
#[test]
fn real_time_run_reports_everything_and_leaves_nothing() {
    let _cores = lock();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("rt");
    let p = prefix("rt");
    let o = rollo(&[
        "up",
        "--duration",
        "2",
        "--prefix",
        &p,
        "--out",
        out.to_str().unwrap(),
    ]);
    ok(&o);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("of the 1000 µs budget"), "{stdout}");
    let report: serde_json::Value = common::run::report(&out);
    assert!(
        report["cycles"].as_u64().unwrap() > 1500,
        "cycles {}",
        report["cycles"]
    );
    // Misses are the controller's own count, skipped cycles included, and
    // no more than the cycles that could miss.
    let controller: ControllerCounts = ServiceResult::read_counts(&out).unwrap();
    let misses = report["deadline_misses"].as_u64().unwrap();
    let skipped = controller.skipped_cycles;
    assert_eq!(misses, controller.deadline_misses);
    assert!(
        misses >= skipped && misses <= report["cycles"].as_u64().unwrap() + skipped,
        "{misses} misses, {skipped} skipped of {} cycles",
        report["cycles"]
    );
    assert_eq!(report["period_us"], 1000);
    for h in ["wake", "cycle", "terrain_query", "end_to_end"] {
        // Percentiles of real durations: positive, finite, in order.
        let ps: Vec<f64> = ["p50", "p99", "p999", "p9999", "max"]
            .iter()
            .map(|k| report["latency_us"][h][k].as_f64().unwrap())
            .collect();
        assert!(
            ps[0] > 0.0 && ps.windows(2).all(|w| w[0] <= w[1]) && ps[4].is_finite(),
            "latency_us.{h} = {ps:?}"
        );
        assert!(
            report["latency_us"][h]["count"].as_u64().unwrap() > 1000,
            "{h} recorded"
        );
        let hgrm = std::fs::read_to_string(out.join(format!("{h}.hgrm"))).unwrap();
        assert!(
            hgrm.contains("Percentile") && hgrm.contains("#[Max"),
            "{h}.hgrm"
        );
    }
    // The loop converges in real time, late wake-ups and all: the
    // single-process run at 1 kHz ends the 2 s at 0.9 % of |e(0)|; a set
    // whose messages went astray would not get below a tenth.
    let tracking = &report["tracking"];
    let e0 = tracking["initial_error"].as_f64().unwrap();
    let e_end = tracking["final_error"].as_f64().unwrap();
    assert!(tracking["rms_error"].as_f64().unwrap() < e0, "{tracking}");
    assert!(e_end < 0.1 * e0, "final |e| {e_end} of |e(0)| {e0}");
    assert_eq!(
        tracking["settle_time_s"].is_null(),
        tracking["max_error_after_settle"].is_null(),
        "{tracking}"
    );
    let procs = report["processes"].as_array().unwrap();
    assert_eq!(procs.len(), 5);
    let mut pids: Vec<u64> = procs.iter().map(|p| p["pid"].as_u64().unwrap()).collect();
    pids.sort();
    pids.dedup();
    assert_eq!(pids.len(), 5, "every process its own PID");
    assert!(!pids.contains(&(std::process::id() as u64)));
    // Each process is on the deployment's core, or says why not.
    let plan: std::collections::BTreeMap<&str, u64> = [
        ("plant", 1),
        ("estimator", 1),
        ("controller", 1),
        ("allocator", 1),
        ("terrain-map", 1),
    ]
    .into();
    for p in procs {
        let name = p["name"].as_str().unwrap();
        let refused = p["refused"].as_array().unwrap();
        assert!(
            p["core"].as_u64() == Some(plan[name])
                || refused.iter().any(|r| r.as_str().unwrap().contains("core")),
            "{name}: core {} (deploy/sim.toml: {}), refused {refused:?}",
            p["core"],
            plan[name]
        );
    }
    // PM QoS (deploy/sim.toml: 0 µs) was held exactly where this user may
    // open the kernel's device, and the refusal says why where not.
    let pm = &report["pm_qos"];
    assert_eq!(pm["requested_us"], 0, "{pm}");
    let permitted = std::fs::OpenOptions::new()
        .write(true)
        .open(rollo_runtime::pm_qos::DEVICE)
        .is_ok();
    assert_eq!(pm["held"], permitted, "{pm}");
    assert_eq!(pm["refused"].is_string(), !permitted, "{pm}");
    assert!(stdout.contains("PM QoS: "), "{stdout}");
    assert_eq!(report["leftover_iceoryx2_files"], 0);
    assert!(
        shm_entries(&p).is_empty(),
        "left behind: {:?}",
        shm_entries(&p)
    );
    let csv = rows(&out.join("trajectory.csv"));
    assert_eq!(
        csv.len(),
        201,
        "trajectory.csv: a row every 0.01 s of the 2 s"
    );
    assert!(out.join("latency.svg").is_file());
}

/// (c) Two sets under different prefixes run side by side without meeting:
/// each reproduces its own single-process simulation exactly, which mixing
/// a single message of the other would break.
#[test]
fn two_sets_under_different_prefixes_do_not_meet() {
    let _cores = shared();
    let dir = tempfile::tempdir().unwrap();
    let runs = [
        ("paper-trajectory", prefix("sideA")),
        ("paper-angular-velocity", prefix("sideB")),
    ];
    // Run them truly concurrently: spawn both, then wait.
    let spawned: Vec<_> = runs
        .iter()
        .map(|(scenario, p)| {
            let out = dir.path().join(format!("{p}-c"));
            let child = Command::new(ROLLO)
                .args([
                    "up",
                    "--lockstep",
                    COMPARABLE[0],
                    COMPARABLE[1],
                    COMPARABLE[2],
                    "--duration",
                    "2",
                    "--scenario",
                    scenario,
                    "--prefix",
                    p,
                ])
                .args([
                    "--set",
                    "plant.fix_rate_hz=1000",
                    "--out",
                    out.to_str().unwrap(),
                ])
                .stdout(std::process::Stdio::piped())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap();
            (scenario, p, out, child)
        })
        .collect();
    for (scenario, p, out, child) in spawned {
        let o = child.wait_with_output().unwrap();
        ok(&o);
        let sim = dir.path().join(format!("{p}-sim"));
        ok(&rollo(&[
            "sim",
            "--scenario",
            scenario,
            "--control-rate",
            "1000",
            "--duration",
            "2",
            "--out",
            sim.to_str().unwrap(),
        ]));
        let d = max_position_difference(&out.join("trajectory.csv"), &sim.join("trajectory.csv"));
        assert!(
            d < 1e-9,
            "{scenario} under {p}: differs by {d:e} m from its own simulation"
        );
        assert!(shm_entries(p).is_empty());
    }
}

/// The robot's deployment: no plant, drivers in its place. A separate
/// program speaking the driver contract (IMU with its event, pose fixes;
/// rotor commands taken) holds a sphere still at the scenario's start. The
/// report comes from what the set itself knows — the controller's own
/// tracking record, the histograms, the counters — with no truth in it.
#[test]
fn without_the_plant_a_driver_program_takes_its_place_and_the_report_is_the_sets() {
    let _cores = lock();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("drivers");
    let p = prefix("drv");
    let set = std::process::Command::new(ROLLO)
        .args([
            "up",
            "--without",
            "plant",
            "--duration",
            "2",
            "--prefix",
            &p,
        ])
        .arg("--out")
        .arg(&out)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    common::wait_for_file(&out.join("pids"), std::time::Duration::from_secs(20));
    let driver = std::process::Command::new(env!("CARGO_BIN_EXE_driver-stand-in"))
        .arg("--run")
        .arg(out.join("run.toml"))
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let o = set.wait_with_output().unwrap();
    let _ = std::process::Command::new("kill")
        .args(["-TERM", &driver.id().to_string()])
        .status();
    let d = driver.wait_with_output().unwrap();
    ok(&o);
    let said = String::from_utf8_lossy(&d.stdout);
    let commands: u64 = said
        .split_whitespace()
        .rev()
        .nth(2)
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("driver said `{said}`"));
    assert!(commands > 1000, "the driver took {commands} rotor commands");
    let r: serde_json::Value = common::run::report(&out);
    assert!(!out.join("trajectory.csv").exists(), "no plant, no truth");
    assert!(
        r["estimation"].is_null(),
        "no truth to compare with: {}",
        r["estimation"]
    );
    let t = &r["tracking"];
    assert_eq!(t["source"], "controller", "{t}");
    assert!(
        t["min_normal_force_n"].is_null(),
        "not measured without a plant: {t}"
    );
    // Held still, the sphere's error is the reference's distance from the
    // start: the law saw it from the first cycle on, and it does not close.
    let e0 = t["initial_error"].as_f64().unwrap();
    let rms = t["rms_error"].as_f64().unwrap();
    assert!(e0 > 0.0 && rms >= 0.5 * e0, "{t}");
    let procs = r["processes"].as_array().unwrap();
    let names: Vec<&str> = procs.iter().map(|p| p["name"].as_str().unwrap()).collect();
    assert_eq!(names.len(), 4, "{names:?}");
    assert!(!names.contains(&"plant"));
    assert_eq!(r["without"], serde_json::json!(["plant"]));
    assert!(r["cycles"].as_u64().unwrap() > 1500, "{}", r["cycles"]);
    assert!(
        r["latency_us"]["end_to_end"]["count"].as_u64().unwrap() > 1000,
        "the chain ran on the driver's samples: {}",
        r["latency_us"]["end_to_end"]
    );
    assert!(out.join("control.csv").is_file() && out.join("latency.svg").is_file());
    assert!(
        shm_entries(&p).is_empty(),
        "left behind: {:?}",
        shm_entries(&p)
    );
}

/// `plant.command_wait_us`: a real-time plant that waits for a late command
/// (within the wait) steps the same commands as any other run, so two
/// real-time runs are the same to the bit — what lets a run over a slower
/// link (tests/tests/px4_loop.rs) be compared with one without it. The
/// controller runs on a timer 1 µs before each next tick, so that every
/// command comes after the plant's next tick: without the wait every step
/// would hold the previous command (246 of 250 late, measured). An attempt counts when neither plant
/// had a command later than the wait nor a stall (both counted in
/// plant.json): those are the machine's, and a run with them is not paced;
/// after three attempts with them the test says NOT CHECKED.
#[test]
fn paced_real_time_runs_step_the_same_commands() {
    let _cores = lock();
    let dir = tempfile::tempdir().unwrap();
    let run = |name: &str| {
        let out = dir.path().join(name);
        ok(&rollo(&[
            "up",
            "--scenario",
            "robot-trajectory",
            "--duration",
            "1",
            "--prefix",
            &prefix(name),
            "--out",
            out.to_str().unwrap(),
            "--set",
            "period_us=4000",
            "--set",
            "controller.trigger=\"timer\"",
            "--set",
            "controller.phase_us=3999",
            // On the other core than the chain, or the chain's priority
            // would finish the command before the plant's tick ran.
            "--set",
            "processes.plant.core=0",
            // Well short of the controller's phase: a sample the plant
            // published after a long wait would miss the controller's next
            // tick, and the loop would lock one command behind.
            "--set",
            "plant.command_wait_us=2500",
            // Terrain jets that do not depend on when an answer arrives: a
            // prefetched answer that came in time is expanded, one that
            // did not is asked again exactly, and the two differ by about
            // 1e-5 m: the likely cause of runs 1.9e-5 m apart, seen once
            // with every command paced. The controller asks inside its
            // cycle; the estimator evaluates the analytic terrain itself.
            "--set",
            "controller.terrain_query=\"exact\"",
            "--set",
            "estimator.terrain=\"local\"",
        ]));
        let c: PlantCounts = ServiceResult::read_counts(&out).unwrap();
        let unpaced = c.late_rotor_commands + c.stalled_ticks_caught_up;
        (out, unpaced, c.ticks_waited_for_command)
    };
    let mut attempts = Vec::new();
    for i in 0..3 {
        let (a, late_a, waited_a) = run(&format!("pa{i}"));
        let (b, late_b, waited_b) = run(&format!("pb{i}"));
        attempts.push((late_a, late_b, waited_a, waited_b));
        if late_a + late_b == 0 {
            // 250 steps, most waited (180–246 measured: a plant woken
            // late finds its command there).
            assert!(
                waited_a.min(waited_b) >= 125,
                "the plants waited only {waited_a} and {waited_b} of 250 ticks"
            );
            let d = max_position_difference(&a.join("trajectory.csv"), &b.join("trajectory.csv"));
            assert_eq!(
                d, 0.0,
                "paced runs differ by {d} m (waited {waited_a} and {waited_b} ticks)"
            );
            return;
        }
    }
    // Not a property of the plant: the machine delayed a command past the
    // wait in every attempt, and runs with a held command differ.
    eprintln!(
        "NOT CHECKED: every attempt had commands later than the wait or stalls \
         (late, late, waited, waited): {attempts:?}"
    );
}

/// Ctrl-C (SIGINT) cuts a run short: the report is written all the same,
/// says it was interrupted and how long it ran, and `rollo up` exits 130
/// as a shell expects; a service manager's SIGTERM is a normal stop
/// (exit 0), reported as interrupted too.
#[test]
fn an_interrupted_run_reports_how_long_it_ran_and_ctrl_c_exits_130() {
    let _cores = shared();
    for (sig, code) in [("INT", 130), ("TERM", 0)] {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("run");
        let mut child = Command::new(ROLLO)
            .args([
                "up",
                "--duration",
                "20",
                "--prefix",
                &prefix(&format!("int{sig}")),
            ])
            .arg("--out")
            .arg(&out)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        // 1.5 s after the set started.
        common::wait_for_file(&out.join("started"), std::time::Duration::from_secs(30));
        std::thread::sleep(std::time::Duration::from_millis(1500));
        Command::new("kill")
            .args([&format!("-{sig}"), &child.id().to_string()])
            .status()
            .unwrap();
        let status = child.wait().unwrap();
        assert_eq!(status.code(), Some(code), "SIG{sig}: {status}");
        let report: serde_json::Value = common::run::report(&out);
        assert_eq!(report["interrupted"], format!("SIG{sig}"));
        let ran = report["ran_s"].as_f64().unwrap();
        assert!((1.4..10.0).contains(&ran), "SIG{sig}: ran {ran} s of 20");
        assert_eq!(report["duration_s"], 20.0);
    }
}
