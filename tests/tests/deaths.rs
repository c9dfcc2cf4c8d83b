//! Deaths: every process killed and restarted, a death without restarts,
//! two deaths in one restart window, a killed launcher, and the
//! controller's watchdog when no estimate ever comes. Real processes,
//! spawned by the real launcher, each set under its own prefix.

mod common;

use std::collections::BTreeMap;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::run::{assert_clean, counts, lock, now_ns, pids, report, thrusts};
use common::{ROLLO, ok, rollo};
use rollo_runtime::counts::{AllocatorCounts, ControllerCounts, PlantCounts};
use rollo_runtime::results::ServiceResult;
use serde_json::Value;

/// Every process of the set killed with SIGKILL in turn while the set runs
/// in real time — four by the launcher's `--kill`, the estimator by this
/// test from outside — is detected within a bounded time, its iceoryx2
/// node cleaned, the others go to their safe behaviour, it is restarted,
/// and control resumes.
#[test]
fn every_process_killed_is_detected_restarted_and_control_resumes() {
    let _g = lock();
    let dir = tempfile::tempdir().expect("tempdir");
    let prefix = format!("rollo-kill-{}", std::process::id());
    let up = Command::new(ROLLO)
        .args([
            "up",
            "--duration",
            "11",
            "--prefix",
            &prefix,
            "--kill",
            "plant@2",
            "--kill",
            "controller@4",
            "--kill",
            "terrain-map@8",
            "--kill",
            "allocator@9.5",
            "--out",
        ])
        .arg(dir.path())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("rollo up");
    // The estimator, from outside, 6 s into the run (the set starts within
    // a second or two; the pids file names every process once it is up).
    let started = Instant::now();
    let estimator = loop {
        if let Some(p) = pids(dir.path()).get("estimator") {
            break *p;
        }
        assert!(started.elapsed() < Duration::from_secs(30), "no pids file");
        std::thread::sleep(Duration::from_millis(20));
    };
    std::thread::sleep(Duration::from_secs(6).saturating_sub(started.elapsed()));
    let killed_ns = now_ns();
    let status = Command::new("kill")
        .args(["-9", &estimator.to_string()])
        .status()
        .expect("kill");
    assert!(status.success());
    let out = up.wait_with_output().expect("rollo up");
    ok(&out);
    let r = report(dir.path());
    let period_ns = r["period_us"].as_u64().unwrap() * 1000;
    let faults = r["faults"].as_array().expect("faults");
    let names: Vec<&str> = faults
        .iter()
        .map(|f| f["process"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        [
            "plant",
            "controller",
            "estimator",
            "terrain-map",
            "allocator"
        ],
        "{faults:#?}"
    );
    for f in faults {
        let name = f["process"].as_str().unwrap();
        assert!(f["status"].as_str().unwrap().contains("9"), "{f}");
        // Detection: the launcher holds a pidfd of every child and blocks
        // in poll(2) on them, so it wakes when the kernel has torn the
        // process down. Bounded by 100 periods on this shared machine
        // (measured 2–18 ms; the plant's locked memory takes longest).
        let detection_ns = match f["killed_ns"].as_u64() {
            Some(k) => f["detected_ns"].as_u64().unwrap() - k,
            None => f["detected_ns"].as_u64().unwrap() - killed_ns,
        };
        assert!(
            detection_ns <= 100 * period_ns,
            "{name}: detected after {detection_ns} ns"
        );
        assert!(
            f["dead_nodes_cleaned"].as_u64().unwrap() >= 1,
            "{name}: its iceoryx2 node was not cleaned: {f}"
        );
        assert_eq!(f["restarted"], true, "{name}: {f}");
        // Control resumed: a rotor command without the safe output after
        // the new process was ready.
        let resumed = f["control_resumed_after_us"].as_f64();
        assert!(
            resumed.is_some_and(|us| us < 2.0e6),
            "{name}: control did not resume within 2 s: {f}"
        );
        // Safe behaviour while it was down: every process but the
        // allocator leaves the chain to publish the safe output (the
        // allocator's own death stops the rotor commands: see below).
        if name != "allocator" {
            assert!(
                f["safe_outputs"].as_u64().unwrap() >= 1,
                "{name}: no safe output while it was down: {f}"
            );
        }
    }
    // The allocator died last: the plant (the rotors' driver) saw the
    // commands go stale and fell to the failsafe thrust.
    let plant: PlantCounts = counts(&r);
    assert!(plant.failsafe_ticks >= 1, "{plant:?}");
    assert!(plant.resumed_ticks >= 1, "{plant:?}");
    assert_eq!(r["restarts"], 5);
    // Nothing non-finite reached the rotors.
    assert!(thrusts(dir.path()).iter().flatten().all(|f| f.is_finite()));
    assert_eq!(r["leftover_iceoryx2_files"], 0);
    assert_clean(&prefix);
}

/// With `supervisor.restart = "never"`, a death stops the set, which says
/// who died and why, and leaves nothing behind.
#[test]
fn without_restarts_a_death_stops_the_set_cleanly() {
    let _g = lock();
    let dir = tempfile::tempdir().expect("tempdir");
    let prefix = format!("rollo-never-{}", std::process::id());
    let o = rollo(&[
        "up",
        "--duration",
        "4",
        "--prefix",
        &prefix,
        "--set",
        "supervisor.restart=\"never\"",
        "--kill",
        "allocator@1",
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("allocator died") && err.contains("Never"),
        "{err}"
    );
    assert_clean(&prefix);
}

/// A second death while the first process is still restarting is handled
/// at once: the launcher does not block while a restarted process comes up
/// (its READY is one more event), so the estimator killed as the
/// controller's restart is spawned is detected before that restart is
/// ready, and both come back and control resumes.
#[test]
fn two_deaths_inside_one_restart_window_are_both_handled() {
    let _g = lock();
    let dir = tempfile::tempdir().expect("tempdir");
    let prefix = format!("rollo-two-{}", std::process::id());
    // restart_delay_ms 20: the controller's restart is spawned at ~2.020 s
    // and takes 5–150 ms to be READY (a CI run had it READY before 2.03 s,
    // where the estimator used to die); the estimator dies at 2.021 s.
    let o = rollo(&[
        "up",
        "--duration",
        "4",
        "--prefix",
        &prefix,
        "--kill",
        "controller@2",
        "--kill",
        "estimator@2.021",
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    ok(&o);
    let r = report(dir.path());
    let faults = r["faults"].as_array().expect("faults");
    assert_eq!(faults.len(), 2, "{faults:?}");
    let (first, second) = (&faults[0], &faults[1]);
    assert_eq!(first["process"], "controller");
    assert_eq!(second["process"], "estimator");
    for f in faults {
        assert_eq!(f["restarted"], true, "{f}");
        assert!(f["control_resumed_after_us"].as_f64().is_some(), "{f}");
    }
    let first_ready = first["ready_ns"].as_u64().expect("first restart ready");
    let second_detected = second["detected_ns"].as_u64().unwrap();
    // The premise: the second kill came while the first was restarting.
    let second_killed = second["killed_ns"].as_u64().unwrap();
    assert!(
        second_killed < first_ready,
        "the first restart was READY {} µs after its death, before the second kill: \
         the test's timing premise failed, not the launcher",
        first["restart_us"]
    );
    assert!(
        second_detected < first_ready,
        "the second death was seen {} µs after the first restart was ready",
        (second_detected - first_ready) as f64 / 1e3
    );
    assert_eq!(r["restarts"], 2);
    assert_clean(&prefix);
}

/// The launcher killed with -9: every process of the set sees it at once
/// (PR_SET_PDEATHSIG), stops through its normal path — the allocator
/// leaving the rotors' safe output as its last command — writes its
/// results, and nothing of the set is left in /dev/shm. The order is
/// asserted (the death, then the safe output, then the allocator's exit);
/// the delays are printed (`--nocapture`), not asserted.
#[test]
fn a_killed_launcher_takes_the_set_down_safely() {
    let _g = lock();
    let dir = tempfile::tempdir().expect("tempdir");
    let prefix = format!("rollo-orphan-{}", std::process::id());
    let mut up = Command::new(ROLLO)
        .args(["up", "--duration", "30", "--prefix", &prefix, "--out"])
        .arg(dir.path())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("rollo up");
    let started = Instant::now();
    // Until the set has its START (the launcher writes `started` then):
    // killed before, the processes would end in their start-up, with no
    // results to check. Under load, READY can take longer than a fixed wait.
    while pids(dir.path()).len() < 5 || !dir.path().join("started").exists() {
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "the set never started"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(1000));
    let children = pids(dir.path());
    let killed_ns = now_ns();
    up.kill().expect("kill -9 the launcher");
    up.wait().expect("reap the launcher");
    let killed = Instant::now();
    // Gone (or a zombie of the init that adopted them) well before the 30 s run ends.
    let alive = |pid: u32| {
        std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|s| {
            s.rsplit(')')
                .next()
                .is_some_and(|r| !r.trim_start().starts_with('Z'))
        })
    };
    // Each child's exit as this test sees it (looked at every millisecond).
    let mut exited_ns = BTreeMap::new();
    while exited_ns.len() < children.len() {
        assert!(
            killed.elapsed() < Duration::from_secs(10),
            "still running after the launcher died: {:?}",
            children
                .iter()
                .filter(|(_, p)| alive(**p))
                .collect::<Vec<_>>()
        );
        for (name, &pid) in &children {
            if !exited_ns.contains_key(name) && !alive(pid) {
                exited_ns.insert(name.clone(), now_ns());
            }
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    let ms = |ns: u64| ns.saturating_sub(killed_ns) as f64 / 1e6;
    let mut said = Vec::new();
    for name in children.keys() {
        let v: Value = serde_json::from_str(
            &std::fs::read_to_string(dir.path().join(format!("{name}.json")))
                .unwrap_or_else(|e| panic!("{name}.json: {e}")),
        )
        .expect("json");
        assert!(v["counters"].is_object(), "{name}: {v}");
        let stop = v["marks_ns"]["stop_requested"]
            .as_u64()
            .unwrap_or_else(|| panic!("{name}: no stop_requested mark: {v}"));
        assert!(stop >= killed_ns, "{name} stopped before the launcher died");
        said.push(format!(
            "{name}: stop {:.1}, written {:.1}, exit {:.1}",
            ms(stop),
            ms(v["marks_ns"]["results_written"].as_u64().unwrap()),
            ms(exited_ns[name])
        ));
    }
    let a: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("allocator.json")).unwrap())
            .unwrap();
    assert_eq!(
        ServiceResult::read_counts::<AllocatorCounts>(dir.path())
            .unwrap()
            .final_safe_output,
        1,
        "{a}"
    );
    let safe_ns = a["marks_ns"]["final_safe_output"].as_u64().expect("mark");
    assert!(
        killed_ns <= safe_ns && safe_ns <= exited_ns["allocator"],
        "the death, the safe output, the allocator's exit: {killed_ns}, {safe_ns}, {}",
        exited_ns["allocator"]
    );
    eprintln!(
        "after the launcher's death (ms): rotors' safe output {:.1}, last exit {:.1}\n  {}",
        ms(safe_ns),
        ms(*exited_ns.values().max().unwrap()),
        said.join("\n  ")
    );
    assert_clean(&prefix);
    // The killed launcher could not remove its set lock (harmless: a dead
    // process holds no flock); the test does, leaving nothing behind.
    let lock = rollo_runtime::ipc::SetLock::path(&rollo_runtime::ipc::lock_dir(), &prefix);
    std::fs::remove_file(&lock).unwrap_or_else(|e| panic!("{}: {e}", lock.display()));
}

#[test]
fn with_no_estimate_the_sensor_synchronous_controller_holds_on_its_watchdog() {
    // The estimate trigger waits on the estimate's event with an absolute
    // deadline: with no estimator at all every cycle is a deadline hold,
    // the allocator answers each with its safe output, and the set stops
    // cleanly (the watchdog wait is a poll with a deadline, not a spin).
    holds_on_its_watchdog("socket", "fw");
}

#[test]
fn with_semaphore_events_the_watchdog_holds_and_the_set_stops_cleanly() {
    // The same with `events = "semaphore"`: the deadline is a per-thread
    // timer whose signal interrupts sem_wait, and termination ends every
    // semaphore wait (the set stops within the launcher's grace, results
    // written).
    holds_on_its_watchdog("semaphore", "fs");
}

fn holds_on_its_watchdog(events: &str, tag: &str) {
    let _l = lock();
    let dir = tempfile::tempdir().unwrap();
    let p = format!("{tag}{}", std::process::id());
    let kind = format!("events=\"{events}\"");
    let printed = ok(&rollo(&[
        "up",
        "--duration",
        "1",
        "--without",
        "estimator",
        "--set",
        &kind,
        "--prefix",
        &p,
        "--out",
        dir.path().to_str().unwrap(),
    ]));
    let r = report(dir.path());
    let c: ControllerCounts = counts(&r);
    let cycles = c.cycles;
    // A hold for each of the run's samples (1 to 1000: none is due at the
    // epoch), and the rest while the set stops, after its last sample.
    let in_run = cycles - c.holds_run_ended;
    assert!(
        (900..=1000).contains(&in_run),
        "{in_run} holds in the run: {c:?}"
    );
    assert_eq!(c.estimate_deadline_holds, in_run);
    // None ever came: no estimate, not a stale one, and the summary says so.
    assert_eq!(c.holds_no_estimate, in_run);
    assert!(
        printed.contains(&format!(
            "holds: {in_run} of {cycles} cycles (no estimate {in_run})"
        )) && printed.contains("no estimator took the estimator's place"),
        "{printed}"
    );
    // Every rotor command the plant got was the safe output (lower bound).
    assert!(
        thrusts(dir.path())
            .iter()
            .all(|f| f.iter().all(|&x| x == 0.0))
    );
    assert_clean(&p);
}
