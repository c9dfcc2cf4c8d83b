//! Bad configuration and files are refused at start, with a message that
//! names the file, the key (or line) and the reason, and nothing is left
//! behind.

mod common;

use common::rollo;

/// Runs `rollo args…`, expects a refusal, and returns its message.
fn refused(args: &[&str]) -> String {
    let o = rollo(args);
    assert!(
        !o.status.success(),
        "accepted: {args:?}\n{}",
        String::from_utf8_lossy(&o.stdout)
    );
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn assert_names(msg: &str, parts: &[&str]) {
    for p in parts {
        assert!(msg.contains(p), "`{p}` not named in:\n{msg}");
    }
}

/// A deployment file with `text`, run with `rollo up`: refused naming the
/// file and `parts`; no iceoryx2 file of its prefix left.
fn deployment_refused(text: &str, parts: &[&str]) {
    let dir = tempfile::tempdir().expect("tempdir");
    let file = dir.path().join("deploy.toml");
    std::fs::write(&file, text).expect("write");
    let prefix = format!("rollo-cfg-{}-{}", std::process::id(), text.len());
    let msg = refused(&[
        "up",
        "--duration",
        "1",
        "--config",
        file.to_str().unwrap(),
        "--prefix",
        &prefix,
        "--out",
        dir.path().join("run").to_str().unwrap(),
    ]);
    assert_names(&msg, &[file.to_str().unwrap()]);
    assert_names(&msg, parts);
    assert!(rollo_runtime::ipc::leftover_files(&prefix).is_empty());
}

#[test]
fn unknown_keys_are_refused_with_file_line_and_key() {
    deployment_refused(
        "period_us = 1000\n[controller]\nphse_us = 1\n",
        &["line 3", "phse_us"],
    );
    deployment_refused(
        "[supervisor]\nrestart = \"sometimes\"\n",
        &["line 2", "sometimes"],
    );
}

#[test]
fn missing_values_are_refused_with_the_field() {
    deployment_refused(
        "[[faults]]\ntopic = \"sensors/imu\"\nkind = \"nan\"\nat_s = 1.0\n",
        &["line 1", "missing field `count`"],
    );
    deployment_refused(
        "[rotors]\narm = 0.15\ntilt_deg = 30\ntorque_coefficient = 0.016\nthrust_min = 0\n",
        &["missing field `thrust_max`"],
    );
    deployment_refused(
        "[terrain_map]\nsource = \"map\"\n",
        &["terrain_map.map_file", "needed"],
    );
}

#[test]
fn out_of_range_and_mistyped_values_are_refused_with_the_key() {
    deployment_refused("period_us = 5\n", &["period_us", "outside"]);
    deployment_refused(
        "[processes.controller]\npriority = 120\n",
        &["processes.controller.priority", "0–99"],
    );
    deployment_refused("period_us = \"fast\"\n", &["line 1", "period_us"]);
    // A misspelt process would silently get no pinning and no priority.
    deployment_refused(
        "period_us = 1000\n[processes.contoller]\npriority = 80\n",
        &["line 2", "contoller", "no such process", "controller"],
    );
    deployment_refused(
        "[allocator]\nstale_wrench_cycles = 0\n",
        &["allocator.stale_wrench_cycles", "at least 1"],
    );
    deployment_refused(
        "[plant]\nfix_rate_hz = 300\n",
        &["plant.fix_rate_hz", "divide"],
    );
    deployment_refused(
        "period_us = 4000\n[plant]\ncommand_wait_us = 4000\n",
        &["plant.command_wait_us", "below the period"],
    );
    deployment_refused(
        "[[faults]]\ntopic = \"diagnostics\"\nkind = \"nan\"\nat_s = 1.0\ncount = 2\n",
        &["faults[0].topic", "no fault injection"],
    );
    deployment_refused(
        "[ros2.topics]\nimu = \"rollo/imu\"\n",
        &["ros2.topics.imu", "absolute ROS 2 topic name"],
    );
    deployment_refused(
        "[ros2]\nimu_rate_hz = 1000\n",
        &["ros2.imu_rate_hz", "(0, 100]"],
    );
    deployment_refused("[ros2]\ndomian_id = 3\n", &["line 2", "domian_id"]);
    deployment_refused(
        "cpu_dma_latency_us = \"low\"\n",
        &["line 1", "cpu_dma_latency_us", "\"off\""],
    );
}

/// `rollo pm-qos` holds the run file's CPU latency QoS until SIGTERM, and
/// refuses, naming the file and why, a run file that asks for none.
#[test]
fn pm_qos_holds_until_stopped_and_refuses_a_run_file_that_asks_for_none() {
    let dir = tempfile::tempdir().expect("tempdir");
    let write = |name: &str, set: &[&str]| {
        let out = dir.path().join(name);
        let cfg = dir.path().join(format!("{name}.toml"));
        std::fs::write(&cfg, set.join("\n") + "\n").unwrap();
        let o = rollo(&[
            "run-file",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        out.join("run.toml")
    };
    let off = write("off", &["cpu_dma_latency_us = \"off\""]);
    let msg = refused(&["pm-qos", "--run", off.to_str().unwrap()]);
    assert_names(&msg, &[off.to_str().unwrap(), "not asked"]);
    // Built-in sim.toml's 0, laid under the file.
    let zero = write("zero", &[]);
    let writable = std::fs::OpenOptions::new()
        .write(true)
        .open(rollo_runtime::pm_qos::DEVICE)
        .is_ok();
    if !writable {
        let msg = refused(&["pm-qos", "--run", zero.to_str().unwrap()]);
        assert_names(&msg, &["0 µs refused", rollo_runtime::pm_qos::DEVICE]);
        return;
    }
    let mut held = std::process::Command::new(common::ROLLO)
        .args(["pm-qos", "--run", zero.to_str().unwrap()])
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("rollo pm-qos");
    let mut line = String::new();
    std::io::BufRead::read_line(
        &mut std::io::BufReader::new(held.stdout.as_mut().unwrap()),
        &mut line,
    )
    .unwrap();
    assert!(line.contains("held at 0 µs"), "{line}");
    let mut now = [0u8; 4];
    std::io::Read::read_exact(
        &mut std::fs::File::open(rollo_runtime::pm_qos::DEVICE).unwrap(),
        &mut now,
    )
    .unwrap();
    assert_eq!(i32::from_ne_bytes(now), 0, "the kernel's effective request");
    let kill = std::process::Command::new("kill")
        .args(["-TERM", &held.id().to_string()])
        .status()
        .expect("kill");
    assert!(kill.success());
    let status = held.wait().unwrap();
    assert!(status.success(), "stopped by SIGTERM: {status}");
}

#[test]
fn a_faults_file_is_checked_like_the_deployment() {
    let dir = tempfile::tempdir().expect("tempdir");
    let file = dir.path().join("faults.toml");
    std::fs::write(
        &file,
        "[[faults]]\ntopic = \"sensors/imu\"\nkind = \"nan\"\nat_s = 1.0\ncount = 0\n",
    )
    .unwrap();
    let msg = refused(&["up", "--duration", "1", "--faults", file.to_str().unwrap()]);
    assert_names(&msg, &[file.to_str().unwrap(), "faults[0].count"]);
    std::fs::write(
        &file,
        "[[faults]]\ntopic = \"sensors/imu\"\nknd = \"nan\"\n",
    )
    .unwrap();
    let msg = refused(&["up", "--duration", "1", "--faults", file.to_str().unwrap()]);
    assert_names(&msg, &[file.to_str().unwrap(), "line 3", "knd"]);
}

#[test]
fn a_rotor_geometry_without_full_rank_is_refused() {
    deployment_refused(
        "[rotors]\narm = 0.15\ntilt_deg = 0\ntorque_coefficient = 0.016\nthrust_min = 0\nthrust_max = 6\n",
        &["rotors", "rank"],
    );
    // The scenario's own geometry keys too.
    let msg = refused(&[
        "up",
        "--lockstep",
        "--duration",
        "0.1",
        "--param",
        "rotor_tilt_deg=0",
    ]);
    assert_names(&msg, &["rotor_tilt_deg", "rank"]);
}

/// The online identification runs in `rollo sim` only: the set refuses
/// it at start, naming the key and the page that says why, rather than run
/// a controller that would not identify beside a report that says it does.
#[test]
fn identification_is_refused_by_the_set_until_its_controller_identifies() {
    let msg = refused(&[
        "up",
        "--lockstep",
        "--duration",
        "0.1",
        "--param",
        "identify=true",
    ]);
    assert_names(
        &msg,
        &["identify=true", "rollo sim", "docs/rotors-and-governor.md"],
    );
}

#[test]
fn a_terrain_the_sphere_cannot_roll_on_is_refused_at_start() {
    // The crater's curvature radius is 0.77 m at the start: a 3 m sphere
    // touches it at more than one point.
    let msg = refused(&[
        "up",
        "--lockstep",
        "--scenario",
        "paper-angular-velocity",
        "--param",
        "radius=3",
    ]);
    assert_names(&msg, &["radius", "cannot roll", "too concave", "1 − Rκ"]);
    // A reference path that crosses a narrow bump, for the trajectory law.
    let msg = refused(&[
        "sim",
        "--param",
        "terrain={kind=\"gaussian-bumps\",bumps=[{x0=0.0,y0=5.0,amplitude=2.0,width=0.3}]}",
        "--out",
        tempfile::tempdir().unwrap().path().to_str().unwrap(),
    ]);
    assert_names(&msg, &["cannot roll", "reference path at t = "]);
}

#[test]
fn a_missing_map_file_is_refused_naming_it() {
    let dir = tempfile::tempdir().expect("tempdir");
    let missing = dir.path().join("nowhere.rmap");
    let prefix = format!("rollo-nomap-{}", std::process::id());
    let msg = refused(&[
        "up",
        "--duration",
        "1",
        "--terrain-map",
        missing.to_str().unwrap(),
        "--prefix",
        &prefix,
        "--out",
        dir.path().join("run").to_str().unwrap(),
    ]);
    assert_names(
        &msg,
        &[
            "terrain_map.map_file",
            missing.to_str().unwrap(),
            "No such file",
        ],
    );
    assert!(rollo_runtime::ipc::leftover_files(&prefix).is_empty());
}

#[test]
fn bad_scenario_files_and_clouds_name_the_file_and_line() {
    let dir = tempfile::tempdir().expect("tempdir");
    let params = dir.path().join("params.toml");
    std::fs::write(&params, "mass = 1.0\nmas = 2.0\n").unwrap();
    let msg = refused(&[
        "up",
        "--lockstep",
        "--params-file",
        params.to_str().unwrap(),
    ]);
    assert_names(&msg, &[params.to_str().unwrap(), "line 2", "mas"]);
    let cloud = dir.path().join("cloud.xyz");
    std::fs::write(&cloud, "0 0 0\n1 0 0.1\n1 1 zero\n").unwrap();
    let msg = refused(&[
        "terrain",
        "fit",
        cloud.to_str().unwrap(),
        "--out",
        dir.path().join("m.rmap").to_str().unwrap(),
    ]);
    assert_names(&msg, &[cloud.to_str().unwrap(), "line 3"]);
    let run = dir.path().join("run.toml");
    std::fs::write(&run, "prefix = \"x\"\n").unwrap();
    let msg = refused(&["service", "controller", "--run", run.to_str().unwrap()]);
    assert_names(&msg, &[run.to_str().unwrap(), "missing field"]);
}

/// Durations a new user might type: negative ones reach the check (not
/// clap's "unexpected argument"), and one too long for the in-memory
/// record is refused by its key instead of aborting on its allocation.
#[test]
fn durations_out_of_range_are_refused_by_their_key() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let out = out.to_str().unwrap();
    for args in [
        &["sim", "--duration", "-1", "--out", out][..],
        &["sim", "--duration", "1e9", "--out", out],
        &["up", "--duration", "1e9", "--out", out],
        &["run-file", "--duration", "-5", "--out", out],
    ] {
        let msg = refused(args);
        assert_names(&msg, &["key `duration`"]);
        assert!(
            !msg.contains("unexpected argument") && !msg.contains("alloc"),
            "{msg}"
        );
    }
    let msg = refused(&[
        "record",
        "--prefix",
        "nothing-here",
        "--duration",
        "-1",
        "--out",
        out,
    ]);
    assert_names(&msg, &["--duration -1", "positive"]);
}

/// A file that is not a recording, given to `rollo replay`: said so, named.
#[test]
fn replaying_a_file_that_is_not_mcap_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let ply = dir.path().join("bowl.ply");
    std::fs::write(
        &ply,
        "ply\nformat ascii 1.0\nelement vertex 0\nend_header\n",
    )
    .unwrap();
    let msg = refused(&["replay", ply.to_str().unwrap(), "--prefix", "not-mcap"]);
    assert_names(&msg, &[ply.to_str().unwrap(), "not an MCAP file"]);
    assert!(!msg.contains("magic"), "{msg}");
}

/// `--help`'s own example runs; switching a terrain's kind by its key
/// alone says what the new kind needs, not the old kind's fields.
#[test]
fn the_help_example_runs_and_a_new_kind_says_what_it_needs() {
    let help = String::from_utf8_lossy(&rollo(&["sim", "--help"]).stdout).into_owned();
    let example = "terrain={kind=\"plane\", height=0.0}";
    assert!(help.contains(example), "{help}");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sim");
    common::ok(&rollo(&[
        "sim",
        "--duration",
        "0.05",
        "--param",
        example,
        "--out",
        out.to_str().unwrap(),
    ]));
    let msg = refused(&[
        "sim",
        "--param",
        "terrain.kind=\"plane\"",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_names(&msg, &["height", "give the whole table"]);
    assert!(!msg.contains("bumps"), "{msg}");
}
