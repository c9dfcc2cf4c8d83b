//! What the system tests read of a run and check after it: its report,
//! its processes' counters and PIDs, the plant's thrusts, and that nothing
//! of its prefix is left; and the lock that runs real-time sets one at a
//! time within a test binary.

use std::collections::BTreeMap;
use std::path::Path;

use rollo_runtime::counts::Counts;
use serde_json::Value;

/// Real-time sets run one at a time: two at once on two cores starve each
/// other and the timing figures below would be the machine's, not the set's.
static REAL_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

pub fn lock() -> std::sync::MutexGuard<'static, ()> {
    REAL_TIME.lock().unwrap_or_else(|e| e.into_inner())
}

/// The run folder `dir`'s `report.json`.
pub fn report(dir: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).expect("report"))
        .expect("json")
}

/// The run folder's `pids`: each process's name and PID.
pub fn pids(dir: &Path) -> BTreeMap<String, u32> {
    std::fs::read_to_string(dir.join("pids"))
        .unwrap_or_default()
        .lines()
        .filter_map(|l| {
            let (n, p) = l.split_once(' ')?;
            Some((n.to_string(), p.parse().ok()?))
        })
        .collect()
}

/// A process's typed counters in the report `r` (all 0 if it is absent).
pub fn counts<C: Counts>(r: &Value) -> C {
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

/// CLOCK_MONOTONIC (ns), the set's clock.
pub fn now_ns() -> u64 {
    rollo_runtime::clock::now_ns()
}

/// Columns `f_1`..`f_6` of the plant's trajectory (N), every row.
pub fn thrusts(dir: &Path) -> Vec<[f64; 6]> {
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
pub fn assert_clean(prefix: &str) {
    let left = rollo_runtime::ipc::leftover_files(prefix);
    assert!(left.is_empty(), "left behind: {left:?}");
}
