//! What the system tests read of a run and check after it: its report,
//! its processes' counters and PIDs, the plant's thrusts, and that nothing
//! of its prefix is left; and the lock that runs real-time sets one at a
//! time within a test binary.

use std::collections::BTreeMap;
use std::path::Path;

use rollo_runtime::counts::Counts;
use serde_json::Value;

/// Real-time sets run one at a time, each alone: two at once on two cores
/// starve each other and the timing figures would be the machine's, not
/// the set's. Lockstep sets, which measure no time, share the cores.
static CORES: std::sync::RwLock<()> = std::sync::RwLock::new(());

/// The cores for a real-time set, alone.
pub fn lock() -> std::sync::RwLockWriteGuard<'static, ()> {
    CORES.write().unwrap_or_else(|e| e.into_inner())
}

/// The cores for a lockstep set, beside other lockstep sets.
pub fn shared() -> std::sync::RwLockReadGuard<'static, ()> {
    CORES.read().unwrap_or_else(|e| e.into_inner())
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

/// A prefix no other test (or run) uses.
pub fn prefix(test: &str) -> String {
    format!("t{}{test}", std::process::id())
}

/// A CSV record's rows after its header, as numbers.
pub fn rows(path: &Path) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(path).unwrap();
    text.lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect()
}

/// Largest difference of the contact point and centre (m) between two runs.
pub fn max_position_difference(a: &Path, b: &Path) -> f64 {
    let (ra, rb) = (rows(a), rows(b));
    assert_eq!(ra.len(), rb.len(), "same number of rows");
    ra.iter()
        .zip(&rb)
        .map(|(x, y)| {
            assert_eq!(x[0], y[0], "same sample times");
            (1..7).map(|i| (x[i] - y[i]).abs()).fold(0.0, f64::max)
        })
        .fold(0.0, f64::max)
}

/// The arguments that make a lockstep set comparable with `rollo sim`:
/// ideal sensors, and the complementary estimator, which takes an exact fix
/// as it is. (The Kalman filter's gyro-bias state takes up the O(Δt⁴)
/// mismatch of its gyro integration against the plant's RK4, ~1e-6 m over
/// 2 s: right for a filter, not bit-for-bit.)
pub const COMPARABLE: [&str; 3] = [
    "--ideal-sensors",
    "--set",
    "estimator.filter=\"complementary\"",
];

/// Files of `prefix` under /dev/shm and the iceoryx2 root (any depth).
pub fn shm_entries(prefix: &str) -> Vec<String> {
    let mut out = Vec::new();
    for dir in ["/dev/shm", "/tmp/iceoryx2"] {
        let mut stack = vec![std::path::PathBuf::from(dir)];
        while let Some(d) = stack.pop() {
            let Ok(rd) = std::fs::read_dir(&d) else {
                continue;
            };
            for e in rd.flatten() {
                let p = e.path();
                if p.is_dir() {
                    stack.push(p);
                } else if e.file_name().to_string_lossy().starts_with(prefix) {
                    out.push(p.display().to_string());
                }
            }
        }
    }
    out
}
