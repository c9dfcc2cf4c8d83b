//! `rollo bench` end to end on a short run: the table, the files and the
//! plots exist and hold what they claim (no timing is asserted: these
//! machines are shared).

use std::process::Command;

#[test]
fn bench_writes_its_table_histograms_and_plots() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bench");
    let o = Command::new(env!("CARGO_BIN_EXE_rollo-under-test"))
        .args([
            "bench",
            "--duration",
            "2",
            "--main-only",
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let table = String::from_utf8_lossy(&o.stdout);
    for needle in [
        "bare timer probe",
        "rollo set (iceoryx2)",
        "socket pipeline",
        "rollo set, semaphore events",
        "rollo set, phase-timed (trigger = timer)",
        "wake chain (socket events)",
        "wake chain (semaphore events)",
        "each hop's wake-up",
        "phase-timed / sensor-synchronous p50",
        "semaphore events / socket events",
        "set wake p99.9 / probe wake p99.9",
        "sockets / iceoryx2",
        "% of one core",
    ] {
        assert!(table.contains(needle), "table lacks `{needle}`:\n{table}");
    }
    let rows: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("bench.json")).unwrap()).unwrap();
    let rows = rows.as_array().unwrap();
    // Under PM QoS where it may be held, and then one idle pair without it.
    let held = table.starts_with("PM QoS: held at 0 µs");
    let without: Vec<&str> = rows
        .iter()
        .filter(|r| r["load"] == "idle, no PM QoS")
        .map(|r| r["what"].as_str().unwrap())
        .collect();
    if held {
        assert_eq!(without, ["rollo set (iceoryx2)", "socket pipeline"]);
        assert!(
            table.contains("idle, no PM QoS: end-to-end p99 sockets / iceoryx2"),
            "{table}"
        );
    } else {
        assert!(without.is_empty(), "{without:?}");
        assert!(table.starts_with("PM QoS: "), "{table}");
    }
    assert_eq!(
        rows.len(),
        14 + without.len(),
        "probe, set, set with semaphores, set phase-timed, sockets, two wake chains × idle, loaded"
    );
    for r in rows {
        let what = r["what"].as_str().unwrap();
        if what.starts_with("rollo set") || what.starts_with("wake chain") {
            let hops: Vec<&str> = r["hops"]
                .as_array()
                .unwrap()
                .iter()
                .map(|h| h[0].as_str().unwrap())
                .collect();
            assert_eq!(hops, ["imu", "estimate", "wrench"], "{what}");
            for h in r["hops"].as_array().unwrap() {
                assert!(h[1]["count"].as_u64().unwrap() > 1000, "{what}: {h}");
            }
        }
        assert!(
            r["wake"]["count"].as_u64().unwrap() > 1000,
            "{}: wake-ups recorded",
            r["what"]
        );
        assert!(r["cycles"].as_u64().unwrap() > 1000);
    }
    for f in [
        "percentiles-idle.svg",
        "percentiles-loaded.svg",
        "idle/probe/wake.hgrm",
        "idle/set/cycle.hgrm",
        "loaded/sockets/end_to_end.hgrm",
        "idle/wake-semaphore/end_to_end.hgrm",
        "loaded/set-timer/cycle.hgrm",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    // stderr is a pipe here: no progress bar is drawn into it.
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        !stderr.contains('\r') && !stderr.contains("[#") && !stderr.contains("%  "),
        "progress drawn into a pipe:\n{stderr}"
    );
}
