//! No wake-up is lost by the set's wait helper (issue 29): a notifier as
//! fast as it can on core 0, a listener on core 1 waiting with
//! `ipc::wait_listener_until` and a 20 ms deadline (`rollo_bench::wake_stress`).
//! A poll that runs to its deadline although a `notify()` began and returned while it
//! waited is a lost wake-up; there must be none. `ROLLO_WAKE_STRESS_N`
//! notifications (default 10⁶; `rollo-bench wake-stress` runs 10⁷ with both
//! helpers, the old one too, for the note).

use rollo_bench::wake_stress::{Helper, run};

#[test]
fn the_wait_helper_loses_no_wake_up_under_a_notification_storm() {
    let n: u64 = std::env::var("ROLLO_WAKE_STRESS_N")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1_000_000);
    let prefix = format!("lostwake{}", std::process::id());
    let r = run(&prefix, Helper::Checked, n).unwrap();
    eprintln!("{r:?}");
    assert!(r.received > 0, "{r:?}");
    assert_eq!(
        r.lost_wakeups, 0,
        "a wait ran to its deadline past a notification: {r:?}"
    );
    // Nothing of the run's prefix is left behind.
    let left = rollo_runtime::ipc::leftover_files(&prefix);
    assert!(left.is_empty(), "left behind: {left:?}");
}
