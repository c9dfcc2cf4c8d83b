//! Faults and bad input: a process killed, data corrupted on every input,
//! a process of another user trying to command the rotors. Real processes,
//! spawned by the real launcher, each set under its own prefix.

mod common;

use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::{ROLLO, ok, rollo};
use rollo_runtime::counts::{
    AllocatorCounts, ControllerCounts, Counts, EstimatorCounts, PlantCounts,
};
use rollo_runtime::results::ServiceResult;
use serde_json::Value;

/// Real-time sets run one at a time: two at once on two cores starve each
/// other and the timing figures below would be the machine's, not the set's.
static REAL_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn lock() -> std::sync::MutexGuard<'static, ()> {
    REAL_TIME.lock().unwrap_or_else(|e| e.into_inner())
}

fn report(dir: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).expect("report"))
        .expect("json")
}

fn pids(dir: &Path) -> BTreeMap<String, u32> {
    std::fs::read_to_string(dir.join("pids"))
        .unwrap_or_default()
        .lines()
        .filter_map(|l| {
            let (n, p) = l.split_once(' ')?;
            Some((n.to_string(), p.parse().ok()?))
        })
        .collect()
}

/// Counter `key` of `process` in a report (0 if absent).
/// A process's typed counters in the report `r` (all 0 if it is absent).
fn counts<C: Counts>(r: &Value) -> C {
    r["processes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|x| x["name"] == C::PROCESS.name())
        .map(|x| {
            rollo_runtime::counts::from_map(&serde_json::from_value(x["counters"].clone()).unwrap())
        })
        .unwrap_or_default()
}

fn now_ns() -> u64 {
    rollo_runtime::clock::now_ns()
}

/// Columns `f_1`..`f_6` of the plant's trajectory (N), every row.
fn thrusts(dir: &Path) -> Vec<[f64; 6]> {
    let text = std::fs::read_to_string(dir.join("trajectory.csv")).expect("trajectory");
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().expect("header").split(',').collect();
    let cols: Vec<usize> = (1..=6)
        .map(|k| {
            head.iter()
                .position(|h| *h == format!("f_{k}"))
                .expect("thrust column")
        })
        .collect();
    lines
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().expect("number")).collect();
            [0, 1, 2, 3, 4, 5].map(|k| v[cols[k]])
        })
        .collect()
}

/// Nothing of `prefix` left under /dev/shm or the iceoryx2 root.
fn assert_clean(prefix: &str) {
    let left = rollo_runtime::ipc::leftover_files(prefix);
    assert!(left.is_empty(), "left behind: {left:?}");
}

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

/// Every kind of bad data on every input of the set, injected into the
/// real streams by the publishers' `[[faults]]` of `deploy/faults-drill.toml`
/// (also checked here to cover every stream): each receiver refuses
/// and counts every one, the counts reach the report, and no rotor
/// command outside the rotors' bounds or non-finite is ever applied.
#[test]
fn bad_data_on_every_input_is_refused_counted_and_never_reaches_the_rotors() {
    let _g = lock();
    let dir = tempfile::tempdir().expect("tempdir");
    let prefix = format!("rollo-bad-{}", std::process::id());
    // The drill docs/faults.md offers: every kind on every stream.
    let drill =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/faults-drill.toml");
    let specs = rollo::launcher::load_faults(&drill).expect("the drill file");
    let drill = drill.to_str().unwrap();
    let o = rollo(&[
        "up",
        "--duration",
        "5",
        "--prefix",
        &prefix,
        "--param",
        "actuators=\"bounded\"",
        "--faults",
        drill,
        "--record",
        dir.path().join("drill.mcap").to_str().unwrap(),
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    ok(&o);
    let r = report(dir.path());
    let injected: u64 = r["faults_injected"]
        .as_object()
        .unwrap()
        .values()
        .map(|v| v.as_u64().unwrap())
        .sum();
    let tried: u64 = specs.iter().map(|f| f.count).sum();
    assert_eq!(injected, tried, "{}", r["faults_injected"]);
    let rejected = |key: &str| r["inputs_rejected"][key].as_u64().unwrap_or(0);
    let gaps = |key: &str| r["sequence_gaps"][key].as_u64().unwrap_or(0);
    // (receiver/input, topic): every fault on the topic is seen there.
    let receivers = [
        ("estimator/imu", "sensors/imu"),
        ("estimator/position", "sensors/position"),
        ("controller/estimate", "state/estimate"),
        ("allocator/wrench", "control/wrench"),
        ("plant/rotors", "actuators/rotors"),
    ];
    use rollo_runtime::faults::FaultKind;
    let reason = |kind: FaultKind| match kind {
        FaultKind::Nan | FaultKind::Infinity => "non_finite",
        FaultKind::OutOfRange => "out_of_range",
        FaultKind::Quaternion => "not_unit_quaternion",
        FaultKind::Future => "from_the_future",
        FaultKind::Past => "too_old",
        FaultKind::Repeat => "repeated",
        FaultKind::Gap => unreachable!("a gap refuses nothing"),
    };
    let mut refused_total = 0;
    for (input, topic) in receivers {
        let on_topic: Vec<_> = specs.iter().filter(|f| f.topic == topic).collect();
        let mut want: BTreeMap<&str, u64> = BTreeMap::new();
        let mut skipped = 0;
        for f in &on_topic {
            if f.kind == FaultKind::Gap {
                skipped += f.count;
            } else {
                *want.entry(reason(f.kind)).or_default() += f.count;
            }
        }
        // Every kind the topic's messages can carry is in the drill.
        for kind in FaultKind::ALL {
            let applies = rollo_runtime::faults::FaultSpec {
                topic: topic.into(),
                kind,
                at_s: 0.0,
                count: 1,
            }
            .validate(0)
            .is_ok();
            assert_eq!(
                on_topic.iter().any(|f| f.kind == kind),
                applies,
                "{topic}: {kind:?} in the drill"
            );
        }
        // Every injected message reached its receiver (the buffers hold
        // 256 samples: a loss is a failure here, never a stand-in for a
        // refusal) and was refused under its own reason, exactly.
        assert_eq!(
            gaps(input),
            skipped,
            "{input}: only the {skipped} skipped numbers are gaps: {}",
            r["sequence_gaps"]
        );
        for (why, n) in want {
            let got = rejected(&format!("{input}/{why}"));
            refused_total += got;
            assert_eq!(
                got, n,
                "{input}/{why}: {got} refused of {n} injected; {}",
                r["inputs_rejected"]
            );
        }
    }
    assert!(refused_total > 0);
    assert!(r["inputs_rejected_total"].as_u64().unwrap() >= refused_total);
    // The refusals are in each receiver's diagnostics too: the last one it
    // published (10 Hz, after the drill's last fault at 2.9 s) carries at
    // least the refusals of the drill and no more than its final count.
    let rec = rollo::recording::Recording::read(&dir.path().join("drill.mcap")).expect("recording");
    let diagnostics: Vec<rollo_interfaces::Diagnostics> = rec.decoded("diagnostics");
    for process in ["estimator", "controller", "allocator", "plant"] {
        let last = diagnostics
            .iter()
            .rfind(|d| d.process == rollo_interfaces::process_name(process))
            .unwrap_or_else(|| panic!("no diagnostics from {process}"));
        let of = |m: &serde_json::Value| -> u64 {
            m.as_object()
                .unwrap()
                .iter()
                .filter(|(k, _)| k.starts_with(&format!("{process}/")))
                .map(|(_, v)| v.as_u64().unwrap())
                .sum()
        };
        let drill_refused: u64 = receivers
            .iter()
            .filter(|(input, _)| input.starts_with(&format!("{process}/")))
            .map(|(input, _)| {
                r["inputs_rejected"]
                    .as_object()
                    .unwrap()
                    .iter()
                    .filter(|(k, _)| k.starts_with(&format!("{input}/")))
                    .map(|(_, v)| v.as_u64().unwrap())
                    .sum::<u64>()
            })
            .sum();
        let held_invalid = if process == "controller" {
            ServiceResult::read_counts::<ControllerCounts>(dir.path())
                .unwrap()
                .holds_invalid_estimate
        } else {
            0
        };
        let all = of(&r["inputs_rejected"]) + held_invalid;
        assert!(
            drill_refused > 0 && last.rejected >= drill_refused && last.rejected <= all,
            "{process}: diagnostics say {} rejected; the drill's refusals {drill_refused}, all {all}",
            last.rejected
        );
    }
    // No thrust outside the rotors' bounds (MODEL.md's 0–6 N) was applied.
    let applied = thrusts(dir.path());
    assert!(applied.len() > 400);
    for f in applied.iter().flatten() {
        assert!(
            f.is_finite() && (0.0..=6.0).contains(f),
            "thrust {f} N applied"
        );
    }
    assert_clean(&prefix);
}

/// The set's shared memory is its user's only: every file of its prefix
/// under /dev/shm and the iceoryx2 root is owner-only, and a process of
/// another user (nobody) cannot open the rotor-command service to
/// publish, while the same program as the set's user can.
#[test]
fn another_user_cannot_publish_rotor_commands() {
    use std::os::unix::fs::{MetadataExt, PermissionsExt};
    let uid = std::fs::metadata("/proc/self").expect("/proc/self").uid();
    if uid != 0 {
        eprintln!("skipped: running a process as another user needs root");
        return;
    }
    let _g = lock();
    let dir = tempfile::tempdir().expect("tempdir");
    let prefix = format!("rollo-perm-{}", std::process::id());
    // Long enough that the owner's publisher below still finds the set
    // running after the intruder gave up: refused access looks to iceoryx2
    // like a service being created, so the intruder retries until the
    // set's creation timeout (rollo_runtime::ipc::CREATION_TIMEOUT, 10 s).
    let up = Command::new(ROLLO)
        .args(["up", "--duration", "20", "--prefix", &prefix, "--out"])
        .arg(dir.path())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("rollo up");
    let started = Instant::now();
    // Until the set has its START (every port is open by then).
    while pids(dir.path()).len() < 5 || !dir.path().join("started").exists() {
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "the set never started"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(500));
    // Every file of the set is its user's only.
    let files = rollo_runtime::ipc::leftover_files(&prefix);
    assert!(files.len() > 20, "{files:?}");
    for f in &files {
        let m = std::fs::metadata(f).expect("metadata");
        assert_eq!(
            m.permissions().mode() & 0o077,
            0,
            "{} is open to others: {:o}",
            f.display(),
            m.permissions().mode()
        );
        assert_eq!(m.uid(), uid, "{}", f.display());
    }
    // The intruder: the same binary, copied where nobody may run it.
    let bin = tempfile::tempdir().expect("tempdir");
    std::fs::set_permissions(bin.path(), std::fs::Permissions::from_mode(0o755)).unwrap();
    let exe = bin.path().join("rollo");
    std::fs::copy(ROLLO, &exe).expect("copy");
    std::fs::set_permissions(&exe, std::fs::Permissions::from_mode(0o755)).unwrap();
    use std::os::unix::process::CommandExt;
    let intruder = Command::new(&exe)
        .args([
            "publish-rotors",
            "--into-live-set",
            "--prefix",
            &prefix,
            "--count",
            "10",
        ])
        .uid(65534)
        .gid(65534)
        .current_dir(bin.path())
        .env("HOME", bin.path())
        .output()
        .expect("run as nobody");
    assert!(
        !intruder.status.success(),
        "nobody published rotor commands: {}",
        String::from_utf8_lossy(&intruder.stdout)
    );
    // The same program as the set's user can: the refusal above is the
    // permissions', not a broken intruder.
    let owner = Command::new(&exe)
        .args([
            "publish-rotors",
            "--into-live-set",
            "--prefix",
            &prefix,
            "--count",
            "1",
        ])
        .output()
        .expect("run as owner");
    ok(&owner);
    // Without being told to intrude, the tool refuses the live set, naming
    // its launcher, and publishes nothing.
    let told_not = Command::new(&exe)
        .args(["publish-rotors", "--prefix", &prefix, "--count", "1"])
        .output()
        .expect("run as owner");
    let said = String::from_utf8_lossy(&told_not.stderr);
    assert!(
        !told_not.status.success() && said.contains(&format!("PID {}", up.id())),
        "{said}"
    );
    let out = up.wait_with_output().expect("rollo up");
    ok(&out);
    assert_clean(&prefix);
}

/// A second death while the first process is still restarting is handled
/// at once: the launcher does not block while a restarted process comes up
/// (its READY is one more event), so the estimator killed 10 ms after the
/// controller's restart was spawned is detected before that restart is
/// ready, and both come back and control resumes.
#[test]
fn two_deaths_inside_one_restart_window_are_both_handled() {
    let _g = lock();
    let dir = tempfile::tempdir().expect("tempdir");
    let prefix = format!("rollo-two-{}", std::process::id());
    // restart_delay_ms 20: the controller's restart is spawned at ~2.02 s
    // and takes 40–150 ms to be READY; the estimator dies at 2.03 s.
    let o = rollo(&[
        "up",
        "--duration",
        "4",
        "--prefix",
        &prefix,
        "--kill",
        "controller@2",
        "--kill",
        "estimator@2.03",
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
fn a_refused_imu_sample_in_lockstep_is_answered_down_the_chain_and_the_run_goes_on() {
    // Before: a refused sample got no estimate, so no command, and the
    // lockstep plant waited for it until it gave up. Now the estimator
    // answers it with an invalid estimate saying why, the controller holds,
    // the allocator gives its safe output, and the plant steps on.
    let dir = tempfile::tempdir().unwrap();
    let p = format!("fi{}", std::process::id());
    ok(&rollo(&[
        "up",
        "--lockstep",
        "--duration",
        "10",
        "--prefix",
        &p,
        "--set",
        "faults=[{topic=\"sensors/imu\",kind=\"nan\",at_s=0.3,count=3}]",
        "--out",
        dir.path().to_str().unwrap(),
    ]));
    let r = report(dir.path());
    assert_eq!(r["cycles"], 10_001, "every step had its command");
    assert_eq!(r["faults_injected"]["plant"], 3);
    assert_eq!(r["inputs_rejected"]["estimator/imu/non_finite"], 3);
    assert_eq!(counts::<EstimatorCounts>(&r).invalid_estimates_published, 3);
    assert_eq!(counts::<ControllerCounts>(&r).holds_invalid_estimate, 3);
    assert_eq!(counts::<AllocatorCounts>(&r).safe_outputs, 3);
    assert_eq!(counts::<PlantCounts>(&r).failsafe_ticks, 0);
    assert_clean(&p);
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
