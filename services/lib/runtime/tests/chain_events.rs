//! The chain's event waits, both kinds: a deadline ends the wait at (not
//! before) its time, a notification ends it at once, and termination ends a
//! wait that has no deadline. One test function: termination is
//! process-wide, so it comes last.

use std::time::Duration;

use rollo_runtime::clock::now_ns;
use rollo_runtime::ipc::{EventKind, SetNode, leftover_files, wait_chain_until};
use rollo_runtime::lifecycle::{install_signal_handlers, request_termination};

const TOPIC: &str = "test/chain-event";

fn notify_later(prefix: String, kind: EventKind, after: Duration) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        let node = SetNode::new(&prefix, "notifier").expect("node");
        let n = node.chain_notifier(TOPIC, kind).expect("notifier");
        std::thread::sleep(after);
        n.notify().expect("notify");
    })
}

#[test]
fn chain_waits_end_on_their_deadline_an_event_or_termination() {
    install_signal_handlers();
    let prefix = format!("rollo-events-{}", std::process::id());
    {
        let node = SetNode::new(&prefix, "waiter").expect("node");
        let listeners = [EventKind::Socket, EventKind::Semaphore]
            .map(|k| (k, node.chain_listener(TOPIC, k).expect("listener")));
        for (kind, l) in &listeners {
            // A deadline with no event: false, and not before the deadline.
            let until = now_ns() + 20_000_000;
            assert!(
                !wait_chain_until(l, until),
                "{kind:?}: an event from nowhere"
            );
            assert!(now_ns() >= until, "{kind:?}: woke before its deadline");
            // An event while waiting without a deadline: true.
            let t = notify_later(prefix.clone(), *kind, Duration::from_millis(10));
            assert!(
                wait_chain_until(l, u64::MAX),
                "{kind:?}: the event was missed"
            );
            t.join().unwrap();
            // A deadline already past: no wait, the pending state taken.
            assert!(!wait_chain_until(l, now_ns()), "{kind:?}");
        }
        // Termination ends a wait without a deadline, of either kind.
        let t = std::thread::spawn(|| {
            std::thread::sleep(Duration::from_millis(30));
            request_termination();
        });
        for (kind, l) in &listeners {
            let start = now_ns();
            assert!(!wait_chain_until(l, u64::MAX), "{kind:?}");
            assert!(
                now_ns() - start < 5_000_000_000,
                "{kind:?}: termination missed"
            );
        }
        t.join().unwrap();
    }
    for f in leftover_files(&prefix) {
        // Only iceoryx2's node counter, which every node of a domain shares, may stay.
        assert!(f.to_string_lossy().ends_with(".global_mgmt"), "{f:?}");
        std::fs::remove_file(f).expect("remove");
    }
}
