//! The gateway, tested as two computers on one machine: the set with its
//! gateway on one side; on the other, a program in its own mount namespace
//! with a private `/dev/shm` (so only Zenoh's TCP link on loopback reaches
//! the set, multicast scouting off), written in Python with eclipse-zenoh
//! from PyPI and the ground station's library (`tests/zenoh/far_side.py`,
//! `examples/ground_station.py`).

mod common;

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::process::{Command, Stdio};

use common::ROLLO;
use rollo_interfaces::schema::header_of;
use rollo_model::terrain::Terrain;
use rollo_runtime::counts::{
    ControllerCounts, EstimatorCounts, GatewayCounts, PlantCounts, TerrainMapCounts,
};
use rollo_runtime::results::ServiceResult;
use serde_json::Value;

/// The gateway built with the tests (the launcher runs the one named here).
const GATEWAY: &str = env!("CARGO_BIN_EXE_gateway-under-test");
const ZENOH: (&str, &str) = ("eclipse-zenoh>=1.10,<1.11", "zenoh");

/// One real-time set of this file at a time: two would share the cores.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner())
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// Whether this machine lets us make a mount namespace with a private
/// `/dev/shm` (root, or user namespaces); said loudly when not.
fn private_shm_possible() -> bool {
    let ok = Command::new("unshare")
        .args(["--mount", "--propagation", "private", "--", "sh", "-c"])
        .arg("mount -t tmpfs tmpfs /dev/shm")
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        eprintln!(
            "\n*** SKIPPED: `unshare --mount` with a private /dev/shm is not permitted here; \
             the two-computer test needs it (root or user namespaces) ***\n"
        );
    }
    ok
}

fn json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

fn hex(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect()
}

/// The set (real time, 10 s, recorded, its gateway behind a password and
/// killed with -9 at 1.5 s) and the far computer (9 s, acting from 2 s of
/// robot time, after the restart, so that the restarted gateway's counts
/// are the whole story). What the far side saw is checked against the set's
/// own records.
#[test]
fn two_computers_telemetry_commands_fixes_terrain_intruders_and_link_loss() {
    let _one = one_at_a_time();
    if !private_shm_possible() {
        return;
    }
    let Some(py) = common::python::with_packages(&[ZENOH]) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("set");
    let creds = dir.path().join("credentials.txt");
    std::fs::write(&creds, "# who may talk to the robot\nground:g00d-pass\n").unwrap();
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let prefix = format!("rollo-gw-{}", std::process::id());
    // A map of the scenario's terrain for the far side to send, as a user
    // makes one: a sampled cloud (0.1 m, 2 mm noise), fitted; made before
    // the set starts, so that the far side connects within its first second.
    let cloud = dir.path().join("site.pcd");
    let map_file = dir.path().join("site.rmap");
    common::ok(&common::rollo(&[
        "terrain",
        "sample",
        "--scenario",
        "paper-trajectory",
        "--spacing",
        "0.1",
        "--noise",
        "0.002",
        "--format",
        "pcd-binary",
        "--out",
        cloud.to_str().unwrap(),
    ]));
    common::ok(&common::rollo(&[
        "terrain",
        "fit",
        cloud.to_str().unwrap(),
        "--out",
        map_file.to_str().unwrap(),
    ]));
    let rec = dir.path().join("rec.mcap");
    let far_json = dir.path().join("far.json");
    let up = Command::new(ROLLO)
        .env("ROLLO_GATEWAY", GATEWAY)
        .args([
            "up",
            "--gateway",
            "--duration",
            "10",
            "--kill",
            "gateway@1.5",
        ])
        .args(["--prefix", &prefix, "--record"])
        .arg(&rec)
        .arg("--set")
        .arg(format!("gateway.listen=[\"{endpoint}\"]"))
        .arg("--set")
        .arg(format!("gateway.credentials_file=\"{}\"", creds.display()))
        .arg("--out")
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let examples = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("zenoh/far_side.py");
    let mut cmd = Command::new("unshare");
    cmd.args(["--mount", "--propagation", "private", "--", "sh", "-c"])
        .arg("mount -t tmpfs tmpfs /dev/shm && exec \"$0\" \"$@\"")
        .arg(&py.exe)
        .arg(&script)
        .args([
            "--connect",
            &endpoint,
            "--user",
            "ground",
            "--password",
            "g00d-pass",
        ])
        .arg("--library")
        .arg(&examples)
        .args(["--duration", "9", "--out"])
        .arg(&far_json)
        .arg("--map")
        .arg(&map_file);
    if let Some(p) = &py.path {
        cmd.env("PYTHONPATH", p);
    }
    let far_out = cmd.output().unwrap();
    let set_out = up.wait_with_output().unwrap();
    assert!(
        set_out.status.success(),
        "rollo up failed:\n{}",
        String::from_utf8_lossy(&set_out.stderr)
    );
    assert!(
        far_out.status.success(),
        "the far side failed:\n{}{}",
        String::from_utf8_lossy(&far_out.stdout),
        String::from_utf8_lossy(&far_out.stderr)
    );
    let f = json(&far_json);
    let report = json(&out.join("report.json"));

    // Only TCP connected them: the far side's /dev/shm has nothing of iceoryx2.
    let shm: Vec<&str> = f["dev_shm"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert!(
        shm.iter()
            .all(|n| !n.contains("iox2") && !n.contains(&prefix)),
        "{shm:?}"
    );

    // Intruders: a wrong password and no credentials are refused.
    for who in ["intruder_wrong_password", "intruder_no_credentials"] {
        assert_eq!(f[who]["refused"], true, "{who}: {}", f[who]);
    }

    // What the gateway sent (CDR) is the allow-list, each key with its type.
    let allowed: BTreeMap<&str, &str> = [
        ("state/estimate", "rollo.StateEstimate.v2"),
        ("control/reference", "rollo.ControlReference.v1"),
        ("actuators/rotors", "rollo.RotorCommand.v1"),
        ("diagnostics", "rollo.Diagnostics.v1"),
        ("truth/state", "rollo.TrueState.v1"),
    ]
    .into();
    let mut relayed = BTreeSet::new();
    for (_, k) in f["keys"].as_object().unwrap() {
        let enc = k["encoding"].as_str().unwrap();
        if let Some(ty) = enc.strip_prefix("application/cdr;") {
            let topic = k["key"]
                .as_str()
                .unwrap()
                .strip_prefix("rollo/rollo/")
                .unwrap();
            assert_eq!(allowed.get(topic), Some(&ty), "{k}");
            relayed.insert(topic.to_string());
        }
    }
    assert_eq!(relayed.len(), allowed.len(), "{relayed:?}");

    // Telemetry arrives byte-identical: each estimate the far side got is
    // the recorded message of the same sequence number.
    let buf = std::fs::read(&rec).unwrap();
    let mut recorded: BTreeMap<u64, Vec<u8>> = BTreeMap::new();
    let mut rotor_thrusts = Vec::new();
    for m in mcap::MessageStream::new(&buf).unwrap() {
        let m = m.unwrap();
        // Channels are the services' full names, `{prefix}/{topic}`.
        let topic = m
            .channel
            .topic
            .strip_prefix(&format!("{prefix}/"))
            .unwrap_or("");
        if topic == "state/estimate" {
            let seq = header_of(&m.data).unwrap().seq;
            recorded.insert(seq, m.data.to_vec());
        } else if topic == "actuators/rotors" {
            let r: rollo_interfaces::RotorCommand =
                rollo_interfaces::schema::from_cdr(&m.data).unwrap();
            rotor_thrusts.extend(r.thrust);
        }
    }
    let estimates = f["estimates"].as_array().unwrap();
    assert!(estimates.len() > 300, "{} estimates", estimates.len());
    for e in estimates {
        let b = hex(e.as_str().unwrap());
        let seq = header_of(&b).unwrap().seq;
        assert_eq!(
            recorded.get(&seq),
            Some(&b),
            "estimate {seq} differs from the recording ({} recorded, {:?}..{:?})",
            recorded.len(),
            recorded.keys().next(),
            recorded.keys().last()
        );
    }

    // Link loss: the gateway killed with -9 at 1.5 s was restarted, and the
    // telemetry came back: estimates on both sides of the kill and to the
    // end, the gap between them (detection, restart, and the far client's
    // reconnection, which Zenoh retries after 1 s) under 3 s.
    assert_eq!(report["restarts"], 1, "{}", report["faults"]);
    assert_eq!(report["faults"][0]["process"], "gateway");
    let ts: Vec<f64> = f["estimate_rows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r[0].as_f64().unwrap())
        .collect();
    let gap = ts.windows(2).map(|w| w[1] - w[0]).fold(0.0, f64::max);
    assert!(
        ts[0] < 1.0 && *ts.last().unwrap() > 7.5,
        "{:?}..{:?}",
        ts.first(),
        ts.last()
    );
    assert!(
        gap > 0.1 && gap < 3.0,
        "the largest gap in the telemetry: {gap} s"
    );

    // The path command changed the controller's target: from its start
    // time the relayed reference is the new circle's, in the path's time.
    let ctl: ControllerCounts = ServiceResult::read_counts(&out).unwrap();
    assert_eq!(ctl.paths_taken, 1);
    assert_eq!(ctl.active_path_id, 7);
    let start = f["path"]["start_time_s"].as_f64().unwrap();
    let (mut before, mut after) = (0, 0);
    for r in f["references"].as_array().unwrap() {
        let v: Vec<f64> = r
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        let t = v[0];
        let (x, y) = if t >= start {
            after += 1;
            let s = t - start;
            (1.0 + 2.0 * (0.5 * s).cos(), 2.0 * (0.5 * s).sin())
        } else {
            before += 1;
            (5.0 * t.cos(), 5.0 * t.sin())
        };
        assert!(
            (v[1] - x).abs() < 1e-9 && (v[2] - y).abs() < 1e-9,
            "reference at {t} s: ({}, {}), expected ({x}, {y}) (path from {start} s)",
            v[1],
            v[2]
        );
    }
    assert!(before > 50 && after > 200, "{before} before, {after} after");

    // The remote pose fixes were fused (not the sample's own: asynchronous;
    // a sample with its own fix leaves them for the next) and none rejected
    // by the filter's gate: each reaches the estimator tens of ms after its
    // instant, while the robot rolls at up to 5 m/s, and is compared with
    // the estimate of that instant. One the estimator did not fuse is
    // counted (superseded by a newer one when the estimator stalled a fix
    // period, expired, evicted, too old by its own time). A NaN fix was
    // refused at the gateway, counted.
    let est: EstimatorCounts = ServiceResult::read_counts(&out).unwrap();
    let sent = f["fixes_sent"].as_u64().unwrap();
    let fused = est.async_fixes_fused;
    let lost = est.fixes_superseded + est.fixes_expired + est.fixes_evicted + est.fixes_too_old;
    assert!(sent >= 8, "{sent} fixes sent");
    assert_eq!(fused + lost, sent, "{fused} of {sent} fused, {est:?}");
    assert!(2 * fused >= sent, "{fused} of {sent} fused, {est:?}");
    assert_eq!(est.fixes_rejected, Some(0));

    // The restarted gateway counted everything the far side sent: every
    // fix, the NaN fix refused, the path, the map and the non-map.
    let gw: GatewayCounts = ServiceResult::read_counts(&out).unwrap();
    let topic = |k: &str| gw.per_topic.get(k).copied();
    assert_eq!(topic("in.sensors/position.admitted"), Some(sent));
    assert_eq!(topic("in.sensors/position.refused.non_finite"), Some(1));
    assert_eq!(topic("in.control/path.admitted"), Some(1));
    assert_eq!(gw.maps_admitted, 1);
    assert_eq!(gw.maps_refused, 1);
    assert_eq!(gw.terrain_answered, 4);
    assert_eq!(gw.terrain_undecodable, 1);
    assert_eq!(gw.queue_dropped, 0);

    // The map sent as a file was loaded between answers: the answer after
    // it carries the fit's uncertainty (the analytic terrain's is 0) and
    // matches the map file's own jet.
    let tm: TerrainMapCounts = ServiceResult::read_counts(&out).unwrap();
    assert_eq!(
        (tm.maps_loaded, tm.maps_refused, tm.map_generation),
        (1, 0, 1)
    );
    let after = &f["terrain_after_map"];
    let map = rollo_cloud::spline::SplineMap::load(&map_file).unwrap();
    let jet: Vec<f64> = after["jet"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(jet, map.jet(1.0, 2.0).unwrap().to_array().to_vec());
    assert!(after["height_std_m"].as_f64().unwrap() > 0.0, "{after}");

    // The terrain answered across the link is the set's terrain, bit for
    // bit; a query that is not one gets an error reply.
    let run = rollo_runtime::config::RunConfig::load(&out.join("run.toml")).unwrap();
    let terrain = run.scenario().unwrap().terrain;
    let answers = f["terrain"].as_array().unwrap();
    for a in &answers[..3] {
        let (x, y) = (a["x"].as_f64().unwrap(), a["y"].as_f64().unwrap());
        let jet: Vec<f64> = a["jet"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert_eq!(a["status"], 0);
        assert_eq!(
            jet,
            terrain.jet(x, y).unwrap().to_array().to_vec(),
            "jet at ({x}, {y})"
        );
    }
    assert!(
        answers[3]["garbage"]
            .as_str()
            .unwrap()
            .contains("expected a CDR rollo.TerrainQuery.v1"),
        "{}",
        answers[3]
    );

    // Nothing the allow-list forbids came in: no 99 N rotor command reached
    // the rotors (the far side sent 120 on the rotor, wrench and IMU keys).
    assert!(rotor_thrusts.iter().all(|f| *f != 99.0));
    let plant: PlantCounts = ServiceResult::read_counts(&out).unwrap();
    for (k, v) in &plant.inputs {
        if k.starts_with("input.rotors.") && k != "input.rotors.sequence_gaps" {
            assert_eq!(*v, 0, "{k}");
        }
    }
    assert!(rollo_runtime::ipc::leftover_files(&prefix).is_empty());

    eprintln!(
        "telemetry latency across the link (estimate published → decoded on the far side): p50 {:.0} µs, p99 {:.0} µs; gateway cpu {}",
        f["latency_p50_us"].as_f64().unwrap(),
        f["latency_p99_us"].as_f64().unwrap(),
        report["processes"]
            .as_array()
            .and_then(|p| p.iter().find(|p| p["name"] == "gateway"))
            .map_or(Value::Null, |p| p["cpu_percent_of_one_core"].clone())
    );
}

/// The example ground station, as a user runs it: it prints the robot's
/// state and sends a circle that the controller takes.
#[test]
fn the_ground_station_example_watches_and_sends_a_circle() {
    let _one = one_at_a_time();
    let Some(py) = common::python::with_packages(&[ZENOH]) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("set");
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let prefix = format!("rollo-gs-{}", std::process::id());
    let up = Command::new(ROLLO)
        .env("ROLLO_GATEWAY", GATEWAY)
        .args(["up", "--gateway", "--duration", "7", "--prefix", &prefix])
        .arg("--set")
        .arg(format!("gateway.listen=[\"{endpoint}\"]"))
        .arg("--out")
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/ground_station.py");
    // Until the gateway is up (the set starts), then 4 s of watching.
    let mut o = None;
    let mut last_err = String::new();
    for _ in 0..30 {
        let r = py
            .command()
            .arg(&script)
            .args(["--connect", &endpoint, "--duration", "4", "--every", "0.25"])
            .args(["--circle", "0,0,2,0.5", "--start-in", "0.5", "--json"])
            .output()
            .unwrap();
        if r.status.success() {
            o = Some(r);
            break;
        }
        last_err = String::from_utf8_lossy(&r.stderr).into_owned();
        std::thread::sleep(std::time::Duration::from_millis(200));
    }
    let Some(o) = o else {
        let set = up.wait_with_output().unwrap();
        panic!(
            "the ground station never connected: {last_err}\nthe set: {}",
            String::from_utf8_lossy(&set.stderr)
        );
    };
    let set_out = up.wait_with_output().unwrap();
    assert!(
        set_out.status.success(),
        "{}",
        String::from_utf8_lossy(&set_out.stderr)
    );
    let lines: Vec<Value> = String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert!(lines.len() >= 10, "{lines:?}");
    // The robot converges onto the new circle (radius 2 about the origin).
    let last = lines.last().unwrap();
    let c = &last["contact"];
    let r = (c[0].as_f64().unwrap().powi(2) + c[1].as_f64().unwrap().powi(2)).sqrt();
    assert!((r - 2.0).abs() < 0.3, "at radius {r} m: {last}");
    let ctl: ControllerCounts = ServiceResult::read_counts(&out).unwrap();
    assert_eq!(ctl.paths_taken, 1);
    assert!(rollo_runtime::ipc::leftover_files(&prefix).is_empty());
}

/// Bad gateway settings are refused before anything starts, naming the key
/// or the file and line.
#[test]
fn bad_gateway_settings_name_the_key_or_the_line() {
    let o = Command::new(ROLLO)
        .env("ROLLO_GATEWAY", GATEWAY)
        .args(["up", "--gateway", "--duration", "1", "--set"])
        .arg("gateway.inbound=[\"actuators/rotors\"]")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains("gateway.inbound") && err.contains("never"),
        "{err}"
    );

    let dir = tempfile::tempdir().unwrap();
    let creds = dir.path().join("creds.txt");
    std::fs::write(&creds, "ground:ok\nno-password-here\n").unwrap();
    let run_dir = dir.path().join("run");
    common::ok(&common::rollo(&[
        "run-file",
        "--out",
        run_dir.to_str().unwrap(),
        "--prefix",
        &format!("rollo-gwbad-{}", std::process::id()),
    ]));
    let run = run_dir.join("run.toml");
    let mut cfg = rollo_runtime::config::RunConfig::load(&run).unwrap();
    cfg.deployment.gateway.credentials_file = Some(creds.clone());
    cfg.deployment.gateway.listen = vec![format!("tcp/127.0.0.1:{}", free_port())];
    cfg.save(&run).unwrap();
    let o = Command::new(GATEWAY)
        .arg("--run")
        .arg(&run)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains(&format!("{}:2", creds.display())) && err.contains("user:password"),
        "{err}"
    );
    // A gateway refused on its own leaves nothing of its prefix behind.
    let prefix = format!("rollo-gwbad-{}", std::process::id());
    let left = rollo_runtime::ipc::leftover_files(&prefix);
    assert!(left.is_empty(), "left behind: {left:?}");
}
