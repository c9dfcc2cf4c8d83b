//! The lost wake-up of issue 29, as a stress (`rollo-bench wake-stress`, and
//! `tests/tests/lost_wakeup.rs`): a notifier thread on core 0 publishes an
//! IMU sample and notifies its event as fast as it can; a listener thread
//! on core 1 waits with a wait helper and a 20 ms deadline, drains the
//! subscriber, and counts the waits that ran to their deadline although a
//! `notify()` began and returned while they waited: a lost wake-up each. (A wait that
//! ends at its deadline with a sample pending is not proof: the notifier
//! may have been descheduled between publishing and notifying, as this
//! VM's stalls do for tens of ms.)
//!
//! iceoryx2 0.10's listener can be left NOTIFIED with an empty socket, after
//! which notifiers send no datagram until a `try_wait`. The set's helper
//! ([`ipc::wait_event_until`]) takes pending notifications before it polls
//! ([`ipc::take_pending`]); [`Helper::PollFirst`] is the helper it replaced
//! (poll, then `try_wait`), kept here only to show the defect.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, mpsc};

use anyhow::{Result, anyhow};
use rollo_interfaces::{Header, ImuSample, topics};
use rollo_runtime::clock::now_ns;
use rollo_runtime::ipc::{self, SetNode};
use rollo_runtime::rt::RealtimePlan;

/// Which wait the listener uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Helper {
    /// The set's: pending notifications first, then `poll(2)`.
    Checked,
    /// The old one: `poll(2)` on the descriptor, then `try_wait`.
    PollFirst,
}

/// What one stress run saw.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct StressResult {
    /// Notifications sent.
    pub notifications: u64,
    /// Samples received (fewer than sent: the subscriber's buffer overflows
    /// safely at this rate).
    pub received: u64,
    /// Waits that ran to their deadline.
    pub timeouts: u64,
    /// Of those, the ones during which a `notify()` returned: a lost
    /// wake-up each.
    pub lost_wakeups: u64,
    /// Of those, the ones that found a sample pending when they ended.
    pub lost_with_sample: u64,
    /// Longest time between two drains that received (ns).
    pub longest_gap_ns: u64,
    /// Wall time of the run (s).
    pub elapsed_s: f64,
}

/// The listener's deadline per wait (ns): a poll that runs to it while a
/// notification came lost that wake-up.
const DEADLINE_NS: u64 = 20_000_000;

/// Runs one stress on `prefix` (an iceoryx2 prefix of its own) with
/// `helper`, `notifications` notifications.
pub fn run(prefix: &str, helper: Helper, notifications: u64) -> Result<StressResult> {
    let started = now_ns();
    let notifier_done = Arc::new(AtomicBool::new(false));
    // Notifications whose notify() has begun, and those whose notify() has
    // returned.
    let begun = Arc::new(AtomicU64::new(0));
    let notified = Arc::new(AtomicU64::new(0));
    let (ready_tx, ready_rx) = mpsc::channel::<()>();
    let listener = {
        let prefix = prefix.to_string();
        let done = notifier_done.clone();
        let begun = begun.clone();
        let notified = notified.clone();
        std::thread::spawn(move || -> Result<StressResult> {
            rollo_runtime::rt::apply(&RealtimePlan {
                core: Some(1),
                ..RealtimePlan::default()
            });
            let node = SetNode::new(&prefix, "stress-listener")?;
            let sub = node.subscriber::<ImuSample>(topics::IMU)?;
            let listener = node.listener(topics::IMU)?;
            ready_tx.send(()).map_err(|e| anyhow!("{e}"))?;
            let mut r = StressResult::default();
            let mut last_rx = now_ns();
            loop {
                // Notifications begun before the wait: the last of them may
                // have woken the previous wait and been taken by it.
                let before = begun.load(Ordering::Acquire);
                let until = now_ns() + DEADLINE_NS;
                // Whether the poll itself ran to its deadline (a stall of
                // this thread past the deadline after a wake-up is not one).
                let (woke, timed_out) = match helper {
                    Helper::Checked => match ipc::wait_listener_until(&listener, until) {
                        ipc::Wake::Deadline { then_pending } => (then_pending, true),
                        ipc::Wake::Interrupted => (false, false),
                        ipc::Wake::Pending | ipc::Wake::Notified => (true, false),
                    },
                    Helper::PollFirst => {
                        let ready = ipc::wait_fds_until(&[ipc::listener_fd(&listener)], until);
                        (ipc::take_pending(&listener), !ready)
                    }
                };
                let notified_at_end = notified.load(Ordering::Acquire);
                let running = !done.load(Ordering::Acquire);
                let mut n = 0;
                while sub
                    .receive()
                    .map_err(|e| anyhow!("receiving: {e:?}"))?
                    .is_some()
                {
                    n += 1;
                }
                let now = now_ns();
                if n > 0 {
                    r.received += n;
                    r.longest_gap_ns = r.longest_gap_ns.max(now - last_rx);
                    last_rx = now;
                }
                if timed_out {
                    r.timeouts += 1;
                    // A notify() that began after the wait started and
                    // returned before it ended must have woken it. (Counting
                    // from the notifications returned before the wait, as
                    // this did, took the last notification, which woke the
                    // previous wait before its notify() had returned, for a
                    // lost one: CI, 1 in 10⁶, with no sample pending.)
                    if notified_at_end > before {
                        r.lost_wakeups += 1;
                        r.lost_with_sample += u64::from(n > 0);
                    }
                }
                if !running && n == 0 && !woke {
                    return Ok(r);
                }
            }
        })
    };
    ready_rx
        .recv()
        .map_err(|_| anyhow!("the listener did not start"))?;
    let notifier = {
        let prefix = prefix.to_string();
        let done = notifier_done.clone();
        let begun = begun.clone();
        let notified = notified.clone();
        std::thread::spawn(move || -> Result<()> {
            rollo_runtime::rt::apply(&RealtimePlan {
                core: Some(0),
                ..RealtimePlan::default()
            });
            let node = SetNode::new(&prefix, "stress-notifier")?;
            let publisher = node.publisher::<ImuSample>(topics::IMU)?;
            let notifier = node.notifier(topics::IMU)?;
            for k in 1..=notifications {
                begun.store(k, Ordering::Release);
                let now = now_ns();
                publisher
                    .send_copy(ImuSample {
                        header: Header::new(k, now, now),
                        ..ImuSample::default()
                    })
                    .map_err(|e| anyhow!("publishing: {e:?}"))?;
                notifier.notify().map_err(|e| anyhow!("notifying: {e:?}"))?;
                notified.store(k, Ordering::Release);
            }
            done.store(true, Ordering::Release);
            Ok(())
        })
    };
    let sent = notifier
        .join()
        .map_err(|_| anyhow!("the notifier panicked"));
    notifier_done.store(true, Ordering::Release);
    sent??;
    let mut r = listener
        .join()
        .map_err(|_| anyhow!("the listener panicked"))??;
    r.notifications = notifications;
    r.elapsed_s = (now_ns() - started) as f64 * 1e-9;
    // Both nodes are gone: only iceoryx2's node counter of the prefix
    // stays, and it goes too.
    for f in ipc::leftover_files(prefix) {
        if f.to_string_lossy().ends_with(".global_mgmt") {
            let _ = std::fs::remove_file(f);
        }
    }
    Ok(r)
}

/// Prints one result as a line.
pub fn print(helper: Helper, r: &StressResult) {
    println!(
        "{helper:?}: {} notifications in {:.1} s, {} received, {} waits to the deadline, {} of them lost wake-ups (a notify began and returned meanwhile; {} with a sample pending), longest gap {:.2} ms",
        r.notifications,
        r.elapsed_s,
        r.received,
        r.timeouts,
        r.lost_wakeups,
        r.lost_with_sample,
        r.longest_gap_ns as f64 * 1e-6
    );
}
