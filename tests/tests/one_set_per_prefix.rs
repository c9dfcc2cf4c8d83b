//! Two sets on one prefix, tried as a new user would (`rollo up --prefix
//! clash` twice): the second is refused, naming the first's launcher, and
//! the first runs as if alone.

mod common;

use rollo_runtime::counts::{ControllerCounts, EstimatorCounts, PlantCounts};
use rollo_runtime::results::ServiceResult;
use std::process::{Command, Stdio};

#[test]
fn a_second_set_on_a_held_prefix_is_refused_and_the_first_runs_undisturbed() {
    let dir = tempfile::tempdir().unwrap();
    let prefix = format!("clash{}", std::process::id());
    let first_out = dir.path().join("first");
    let first = Command::new(common::ROLLO)
        .args(["up", "--duration", "3", "--prefix", &prefix, "--out"])
        .arg(&first_out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Once the first set runs (its epoch written), a second on its prefix.
    common::wait_for_file(
        &first_out.join("started"),
        std::time::Duration::from_secs(30),
    );
    let second_out = dir.path().join("second");
    let second = common::rollo(&[
        "up",
        "--duration",
        "1",
        "--prefix",
        &prefix,
        "--out",
        second_out.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&second.stderr);
    assert!(!second.status.success(), "the second set ran: {err}");
    assert!(
        err.contains(&format!(
            "prefix `{prefix}` is held by a running set (launcher PID {})",
            first.id()
        )),
        "{err}"
    );
    assert!(!second_out.exists(), "the refused set made its run folder");
    // A publishing tool is refused on it too, before it opens anything.
    let replay = common::rollo(&["replay", "no-such.mcap", "--prefix", &prefix]);
    let err = String::from_utf8_lossy(&replay.stderr);
    assert!(!replay.status.success(), "replayed into a live set: {err}");
    assert!(
        err.contains(&format!(
            "rollo replay: prefix `{prefix}` is held by a running set (launcher PID {})",
            first.id()
        )),
        "{err}"
    );
    let first_stderr = {
        let o = first.wait_with_output().unwrap();
        let e = String::from_utf8_lossy(&o.stderr).into_owned();
        assert!(o.status.success(), "{e}");
        e
    };
    // It said where it runs before running, and ran alone: one estimate
    // per sample of its own plant, none conflicting, no gaps (its holds
    // are this machine's load, not another set: not counted here).
    assert!(
        first_stderr.contains(&format!("on prefix `{prefix}`")),
        "{first_stderr}"
    );
    let plant: PlantCounts = ServiceResult::read_counts(&first_out).unwrap();
    let estimator: EstimatorCounts = ServiceResult::read_counts(&first_out).unwrap();
    let controller: ControllerCounts = ServiceResult::read_counts(&first_out).unwrap();
    assert_eq!(estimator.estimates, plant.steps + 1, "{estimator:?}");
    assert_eq!(estimator.inputs.get("input.imu.sequence_gaps"), Some(&0));
    assert_eq!(controller.conflicting_estimates, 0);
    // And the lock is gone with it.
    assert!(!rollo_runtime::ipc::SetLock::path(&rollo_runtime::ipc::lock_dir(), &prefix).exists());
    assert!(rollo_runtime::ipc::leftover_files(&prefix).is_empty());
    // With no set left, the read-only tools say so instead of waiting or
    // showing an empty table, and leave nothing behind.
    for args in [
        vec!["top", "--prefix", &prefix, "--frames", "1"],
        vec![
            "echo",
            "state/estimate",
            "--prefix",
            &prefix,
            "--count",
            "1",
        ],
    ] {
        let o = common::rollo(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{args:?}: {err}");
        assert!(
            err.contains(&format!("no live set on prefix `{prefix}`")),
            "{args:?}: {err}"
        );
    }
    assert!(rollo_runtime::ipc::leftover_files(&prefix).is_empty());
}

/// The files of `prefix` in iceoryx2's domain (/dev/shm and its root) that
/// others may read or write, with their modes.
fn open_to_others(prefix: &str) -> Vec<String> {
    use std::os::unix::fs::PermissionsExt;
    rollo_runtime::ipc::leftover_files(prefix)
        .into_iter()
        .filter_map(|f| {
            let mode = std::fs::metadata(&f).ok()?.permissions().mode();
            (mode & 0o077 != 0).then(|| format!("{} {mode:o}", f.display()))
        })
        .collect()
}

/// Every file a rollo command makes in a set's domain is its user's only:
/// the set's own, what the tools that join it add while it runs (`top`,
/// `echo`, `record`), and what `replay` makes on a prefix of its own —
/// iceoryx2 makes its node counter world-writable, and each of them must
/// have made it owner-only.
#[test]
fn every_command_makes_its_files_in_the_domain_owner_only() {
    let dir = tempfile::tempdir().unwrap();
    let prefix = format!("perms{}", std::process::id());
    let out = dir.path().join("set");
    let set = Command::new(common::ROLLO)
        .args(["up", "--duration", "6", "--prefix", &prefix, "--out"])
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    common::wait_for_file(&out.join("started"), std::time::Duration::from_secs(30));
    let mcap = dir.path().join("tools.mcap");
    let tools: [Vec<&str>; 3] = [
        vec!["top", "--prefix", &prefix, "--frames", "1"],
        vec![
            "echo",
            "--prefix",
            &prefix,
            "--count",
            "3",
            "state/estimate",
        ],
        vec![
            "record",
            "--prefix",
            &prefix,
            "--duration",
            "1",
            "--out",
            mcap.to_str().unwrap(),
        ],
    ];
    for args in &tools {
        common::ok(&common::rollo(args));
        let open = open_to_others(&prefix);
        assert!(
            open.is_empty(),
            "after `rollo {}`: {open:?}",
            args.join(" ")
        );
    }
    common::ok(&set.wait_with_output().unwrap());
    assert!(open_to_others(&prefix).is_empty());
    assert!(rollo_runtime::ipc::leftover_files(&prefix).is_empty());

    // Replay on a prefix of its own: while it publishes, and after.
    let replay_prefix = format!("permsreplay{}", std::process::id());
    let mut replay = Command::new(common::ROLLO)
        .args(["replay", "--prefix", &replay_prefix])
        .arg(&mcap)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut seen = 0;
    while replay.try_wait().unwrap().is_none() {
        let files = rollo_runtime::ipc::leftover_files(&replay_prefix);
        seen = seen.max(files.len());
        // The node counter is made, then restricted, as the replay starts:
        // it is checked once the replay is done (it stays).
        let open: Vec<String> = open_to_others(&replay_prefix)
            .into_iter()
            .filter(|f| !f.contains(".global_mgmt"))
            .collect();
        assert!(open.is_empty(), "while `rollo replay` runs: {open:?}");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    assert!(replay.wait().unwrap().success());
    assert!(seen > 0, "replay made no file to check");
    assert!(open_to_others(&replay_prefix).is_empty());
    for f in rollo_runtime::ipc::leftover_files(&replay_prefix) {
        assert!(f.to_string_lossy().ends_with(".global_mgmt"), "{f:?}");
        std::fs::remove_file(f).unwrap();
    }
}
