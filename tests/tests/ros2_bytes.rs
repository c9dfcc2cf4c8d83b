//! Independent byte checks of the ROS 2 bridge's standard messages, both
//! ways, with PyPI `rosbags` (its own CDR serializer for ROS 2 message
//! definitions, not ours): rosbags makes `golden.txt` again exactly (so the
//! bytes the library's golden test decodes are rosbags'), and rosbags
//! reads every message ours encodes as the sample it was built from.

mod common;

#[path = "../../services/lib/ros2/tests/samples/mod.rs"]
mod samples;

use std::path::Path;

#[test]
fn rosbags_makes_the_golden_bytes_and_reads_ours() {
    let Some(py) = common::python::with_packages(&[("rosbags==0.10.9", "rosbags")]) else {
        return;
    };
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let script = root.join("tests/ros2/make_golden.py");
    let made = py.command().arg(&script).arg("--print").output().unwrap();
    assert!(
        made.status.success(),
        "{}",
        String::from_utf8_lossy(&made.stderr)
    );
    let golden = std::fs::read_to_string(root.join("services/lib/ros2/tests/golden.txt")).unwrap();
    assert_eq!(
        String::from_utf8_lossy(&made.stdout),
        golden,
        "golden.txt is not what rosbags makes: run tests/ros2/make_golden.py"
    );

    let dir = tempfile::tempdir().unwrap();
    let ours = dir.path().join("ours.txt");
    let text: String = samples::samples()
        .iter()
        .map(|(n, b)| {
            let hex: String = [0u8, 1, 0, 0]
                .iter()
                .chain(b)
                .map(|x| format!("{x:02x}"))
                .collect();
            format!("{n} {hex}\n")
        })
        .collect();
    std::fs::write(&ours, text).unwrap();
    let read = py
        .command()
        .arg(&script)
        .arg("--check")
        .arg(&ours)
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&read.stdout);
    eprintln!("{said}");
    assert!(
        read.status.success(),
        "{said}{}",
        String::from_utf8_lossy(&read.stderr)
    );
    assert_eq!(
        said.lines()
            .filter(|l| l.contains("rosbags reads ours"))
            .count(),
        8,
        "{said}"
    );
}
