//! Bad input: data corrupted on every input, a process of another user
//! trying to command the rotors, a refused IMU sample in lockstep. Real
//! processes, spawned by the real launcher, each set under its own prefix.

mod common;

use std::collections::BTreeMap;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::run::{assert_clean, counts, lock, pids, report, thrusts};
use common::{ROLLO, ok, rollo};
use rollo_runtime::counts::{AllocatorCounts, ControllerCounts, EstimatorCounts, PlantCounts};
use rollo_runtime::results::ServiceResult;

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
