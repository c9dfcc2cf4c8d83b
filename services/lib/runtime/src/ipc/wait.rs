//! Waiting on the set's events without losing a wake-up: a listener's
//! pending notifications taken before blocking, one `poll(2)` on absolute
//! deadlines beside the termination descriptor, and the chain's events of
//! either kind.

use super::*;

/// The descriptor a socket event's listener is woken through, for a
/// `poll(2)` beside other descriptors.
pub fn listener_fd(listener: &Listener<Svc>) -> std::os::fd::BorrowedFd<'_> {
    use iceoryx2_bb_posix::file_descriptor::FileDescriptorBased;
    // SAFETY: the listener owns this descriptor and outlives the borrow.
    #[allow(unsafe_code)]
    unsafe {
        std::os::fd::BorrowedFd::borrow_raw(listener.file_descriptor().native_handle())
    }
}

/// Takes `listener`'s notifications without blocking; true if there were
/// any. Ask it before blocking on the listener's descriptor, always:
/// iceoryx2 0.10's listener can be left NOTIFIED with an empty socket (a
/// notification that lands between its `try_wait` resetting the state and
/// emptying the socket), and from then on no notifier sends a datagram
/// until the next `try_wait` — a `poll(2)` on the descriptor alone would
/// sleep past a pending notification, to its deadline or for good.
/// `try_wait` reads the notifications' own record, not the socket, and
/// resets that state (docs/upstream/iceoryx2-lost-wakeup.md).
pub fn take_pending(listener: &Listener<Svc>) -> bool {
    let mut got = false;
    let _ = listener.try_wait(|_| got = true);
    got
}

/// The time left until the absolute `until_ns` (CLOCK_MONOTONIC), as a
/// `poll(2)` timeout (zero once past).
pub fn timeout_until(until_ns: u64) -> rustix::time::Timespec {
    let left = until_ns.saturating_sub(crate::clock::now_ns());
    rustix::time::Timespec {
        tv_sec: (left / 1_000_000_000) as i64,
        tv_nsec: (left % 1_000_000_000) as i64,
    }
}

/// How many descriptors [`wait_fds_until`] takes.
pub const MAX_WAIT_FDS: usize = 7;

/// Blocks until one of `fds` is readable, termination is requested
/// ([`crate::lifecycle::termination_fd`]) or the absolute time `until_ns`
/// (CLOCK_MONOTONIC; `u64::MAX`: no deadline) passes, whichever is first:
/// one `poll(2)` with a nanosecond timeout, no allocation. An interrupted
/// poll (a signal) returns like a wake-up. A watchdog wait, never a
/// periodic one: the caller takes what is there before and after. Returns
/// false when the poll ran to its deadline with nothing readable.
pub fn wait_fds_until(fds: &[std::os::fd::BorrowedFd<'_>], until_ns: u64) -> bool {
    use rustix::event::{PollFd, PollFlags, poll};
    assert!(
        !fds.is_empty() && fds.len() <= MAX_WAIT_FDS,
        "1 to {MAX_WAIT_FDS} descriptors"
    );
    let timeout = (until_ns != u64::MAX).then(|| timeout_until(until_ns));
    let term = crate::lifecycle::termination_fd();
    let n = fds.len() + usize::from(term.is_some());
    let mut set: [PollFd<'_>; MAX_WAIT_FDS + 1] = std::array::from_fn(|i| {
        let fd = fds.get(i).copied().or(term).unwrap_or(fds[0]);
        PollFd::from_borrowed_fd(fd, PollFlags::IN)
    });
    !matches!(poll(&mut set[..n], timeout.as_ref()), Ok(0))
}

/// How a wait on a listener ended ([`wait_listener_until`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    /// Notifications were there before blocking: no poll.
    Pending,
    /// The descriptor became readable, and notifications were there.
    Notified,
    /// The poll returned before its deadline with none: a signal, or
    /// termination requested.
    Interrupted,
    /// The poll ran to its deadline; `then_pending`: notifications were
    /// there when it ended (one that came as it timed out).
    Deadline {
        /// Notifications taken after the deadline.
        then_pending: bool,
    },
}

/// [`wait_event_until`], saying how it ended: a watchdog's deadline is
/// told apart from an event, and a stress test can tell a poll that ran to
/// its deadline past a notification.
pub fn wait_listener_until(listener: &Listener<Svc>, until_ns: u64) -> Wake {
    if take_pending(listener) {
        return Wake::Pending;
    }
    let ready = wait_fds_until(&[listener_fd(listener)], until_ns);
    let then = take_pending(listener);
    match (ready, then) {
        (true, true) => Wake::Notified,
        (true, false) => Wake::Interrupted,
        (false, then_pending) => Wake::Deadline { then_pending },
    }
}

/// Blocks until `listener`'s event fires, termination is requested
/// ([`crate::lifecycle::termination_fd`]) or the absolute time `until_ns`
/// (CLOCK_MONOTONIC; `u64::MAX`: no deadline) passes, whichever is first,
/// then takes the event's notifications without blocking. Returns true if
/// the event fired. Notifications already there are taken first and
/// returned at once ([`take_pending`]: never a poll past one); then
/// [`wait_fds_until`] on the listener's descriptor (iceoryx2's own timed
/// wait oversleeps by milliseconds here).
pub fn wait_event_until(listener: &Listener<Svc>, until_ns: u64) -> bool {
    matches!(
        wait_listener_until(listener, until_ns),
        Wake::Pending | Wake::Notified | Wake::Deadline { then_pending: true }
    )
}

/// [`wait_event_until`] without a deadline: until the event fires or
/// termination is requested.
pub fn wait_event(listener: &Listener<Svc>) -> bool {
    wait_event_until(listener, u64::MAX)
}

/// How the chain's events (IMU sample → estimator, estimate → controller,
/// wrench request → allocator) wake their listener: the deployment's
/// `events` key. Every other event of the set is a socket.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EventKind {
    /// iceoryx2's default: a Unix datagram socket per listener, waited in
    /// `poll(2)` with the termination descriptor and a deadline.
    #[default]
    Socket,
    /// A process-shared semaphore (`sem_post` / `sem_wait`, a futex): a
    /// cheaper wake-up; a deadline is a per-thread POSIX timer whose signal
    /// interrupts the wait. Every process of the chain — an external IMU
    /// driver too — must use the same kind.
    Semaphore,
}

/// A notifier of a chain event, of either kind.
#[derive(Debug)]
pub enum ChainNotify {
    /// A socket event.
    Socket(Notifier<Svc>),
    /// A semaphore event.
    Semaphore(Notifier<semaphore::SemaphoreService>),
}

impl ChainNotify {
    /// Wakes the event's listeners.
    pub fn notify(&self) -> Result<(), IpcError> {
        match self {
            Self::Socket(n) => n.notify().map(|_| ()).map_err(IpcError::send("notifying")),
            Self::Semaphore(n) => n.notify().map(|_| ()).map_err(IpcError::send("notifying")),
        }
    }
}

/// A listener of a chain event, of either kind.
#[derive(Debug)]
pub enum ChainListen {
    /// A socket event.
    Socket(Listener<Svc>),
    /// A semaphore event and its deadline timer.
    Semaphore {
        /// The listener.
        listener: Listener<semaphore::SemaphoreService>,
        /// Its deadline timer, signalling the thread that made it.
        timer: semaphore::WatchdogTimer,
    },
}

/// [`wait_event_until`] for a chain event of either kind: until the event
/// fires, termination is requested or `until_ns` (`u64::MAX`: no
/// deadline) passes. Returns true if the event fired.
pub fn wait_chain_until(listener: &ChainListen, until_ns: u64) -> bool {
    match listener {
        ChainListen::Socket(l) => wait_event_until(l, until_ns),
        ChainListen::Semaphore { listener, timer } => {
            let mut got = false;
            if crate::lifecycle::terminating() || crate::clock::now_ns() >= until_ns {
                let _ = listener.try_wait(|_| got = true);
                return got;
            }
            timer.arm(until_ns);
            // sem_wait returns on a post, or with EINTR on the deadline's
            // (or termination's) signal.
            let _ = listener.blocking_wait(|_| got = true);
            // Not left armed past the wait: its signal would interrupt
            // another system call.
            timer.arm(u64::MAX);
            got
        }
    }
}
