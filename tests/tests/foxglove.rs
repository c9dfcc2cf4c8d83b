//! The set live in Foxglove, checked with Foxglove's own client libraries
//! (`tests/foxglove/live_client.mjs`, `bad_client.mjs`: @foxglove/ws-protocol
//! over `ws`, @foxglove/omgidl-parser and -serialization, protobufjs).

use std::process::{Command, Stdio};
use std::time::Duration;

mod common;
use common::ROLLO;

fn node(script: &std::path::Path, args: &[&str]) -> serde_json::Value {
    let o = Command::new("node")
        .arg(script)
        .args(args)
        .output()
        .expect("running node");
    assert!(
        o.status.success(),
        "{} failed:\n{}",
        script.display(),
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).expect("the script's JSON")
}

/// A real-time set with `--foxglove 127.0.0.1:0`: a @foxglove/ws-protocol
/// client sees every service advertised with its schema plus the scene,
/// errors and latency channels, and decodes everything it gets — more than
/// a second of estimates, scene updates with the terrain mesh, both paths,
/// the sphere, the contact point and the arrows. Then bad clients (no
/// protocol the server speaks, garbage, unknown channels, a client-publish
/// advertisement, connections cut mid-handshake and mid-frame) get errors,
/// and a good client afterwards is still served; the set itself runs on
/// untouched: no death, no refused input, nothing left in /dev/shm.
#[test]
fn the_set_is_live_in_foxglove_s_own_client_and_bad_clients_leave_it_untouched() {
    let Some(npm) = common::node::foxglove_packages() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("up");
    let p = format!("fox{}", std::process::id());
    let set = Command::new(ROLLO)
        .args([
            "up",
            "--duration",
            "10",
            "--foxglove",
            "127.0.0.1:0",
            "--prefix",
            &p,
        ])
        .arg("--out")
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("starting the set");
    // The live view writes its address once it listens (a test may poll).
    let addr_file = out.join("foxglove.addr");
    common::wait_for_file(&addr_file, Duration::from_secs(30));
    std::thread::sleep(Duration::from_millis(200));
    let addr = std::fs::read_to_string(&addr_file).unwrap();

    let live = node(&npm.join("live_client.mjs"), &[&addr, "2.5"]);
    let channels = live["channels"].as_array().unwrap();
    let find = |topic: &str| {
        channels
            .iter()
            .find(|c| c["topic"] == topic)
            .unwrap_or_else(|| panic!("{topic} not advertised: {channels:?}"))
    };
    for (topic, schema) in [
        ("/sensors/imu", "rollo::ImuSample"),
        ("/sensors/position", "rollo::PositionFix"),
        ("/truth/state", "rollo::TrueState"),
        ("/state/estimate", "rollo::StateEstimate"),
        ("/control/reference", "rollo::ControlReference"),
        ("/control/wrench", "rollo::WrenchRequest"),
        ("/actuators/rotors", "rollo::RotorCommand"),
        ("/diagnostics", "rollo::Diagnostics"),
        ("/terrain/answers", "rollo::TerrainAnswer"),
    ] {
        let c = find(topic);
        assert_eq!(c["schemaName"], schema);
        assert_eq!(c["schemaEncoding"], "omgidl");
        assert_eq!(c["encoding"], "cdr");
    }
    assert_eq!(find("/scene")["schemaName"], "foxglove.SceneUpdate");
    assert_eq!(find("/errors")["encoding"], "json");
    assert_eq!(find("/latency")["encoding"], "json");
    assert_eq!(channels.len(), 12);
    for (topic, t) in live["topics"].as_object().unwrap() {
        assert!(t["received"].as_u64().unwrap() > 0, "{topic}: nothing");
        assert_eq!(t["decoded"], t["received"], "{topic}");
    }
    assert!(live["estimate_span_s"].as_f64().unwrap() >= 1.0, "{live}");
    let scene = &live["scene"];
    for id in [
        "terrain",
        "reference-path",
        "actual-path",
        "sphere",
        "contact",
        "arrows",
    ] {
        assert!(
            scene["entities"][id].as_u64().unwrap_or(0) > 0,
            "{id}: {scene}"
        );
    }
    // Three body axes, the contact force, and rotor thrusts.
    assert!(scene["arrows"].as_u64().unwrap() >= 5, "{scene}");
    assert_eq!(scene["terrain_triangles"], 2 * 60 * 60);
    let processes = live["latency_processes"].as_array().unwrap();
    for p in ["estimator", "controller", "allocator"] {
        assert!(processes.iter().any(|x| x == p), "{p}: {processes:?}");
    }

    let bad = node(&npm.join("bad_client.mjs"), &[&addr]);
    assert!(
        bad["wrong_protocol"]
            .as_str()
            .unwrap()
            .starts_with("refused"),
        "{bad}"
    );
    let statuses = bad["garbage"]["statuses"].as_array().unwrap();
    assert!(statuses.len() >= 5, "{bad}");
    assert!(statuses.iter().all(|s| s["level"] == 2), "{bad}");
    assert!(bad["estimates_after"].as_u64().unwrap() > 0, "{bad}");

    let o = set.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report: serde_json::Value = common::run::report(&out);
    assert_eq!(
        report["faults"].as_array().unwrap().len(),
        0,
        "{}",
        report["faults"]
    );
    assert_eq!(
        report["inputs_rejected_total"], 0,
        "{}",
        report["inputs_rejected"]
    );
    assert_eq!(report["leftover_iceoryx2_files"], 0);
    let fox = report["processes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["name"] == "foxglove")
        .expect("the live view in the report");
    let c: rollo_runtime::counts::FoxgloveCounts =
        rollo_runtime::counts::from_map(&serde_json::from_value(fox["counters"].clone()).unwrap());
    assert!(c.clients_connected >= 3, "{fox}");
    assert!(c.forwarded > 0, "{fox}");
    assert!(out.join("scene.svg").is_file());
}
