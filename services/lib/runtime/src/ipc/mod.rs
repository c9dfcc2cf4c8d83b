//! iceoryx2 set-up under a prefix.
//!
//! The prefix is both the iceoryx2 domain (`config.global.prefix`, so every
//! shared-memory file and socket of the set is named after it and two sets
//! never share a resource) and the first segment of every service name.
//! iceoryx2's own signal handling is disabled: [`crate::lifecycle`] owns
//! SIGTERM/SIGINT.

use iceoryx2::node::NodeView;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use rollo_interfaces::service_name;

pub mod semaphore;

/// A received sample of `T`.
pub type Received<T> = iceoryx2::sample::Sample<Svc, T, ()>;

/// The unique id of the publisher that sent `s` (a restarted process is a
/// new publisher), for [`rollo_interfaces::validate::Inbox::admit`].
pub fn origin<T: std::fmt::Debug + ZeroCopySend>(s: &Received<T>) -> u128 {
    s.origin().value()
}

/// The iceoryx2 service flavour of the set: inter-process.
pub type Svc = ipc::Service;
/// A publisher of `T`.
pub type Pub<T> = Publisher<Svc, T, ()>;
/// A subscriber of `T`.
pub type Sub<T> = Subscriber<Svc, T, ()>;
/// A notifier.
pub type Notify = Notifier<Svc>;
/// A listener.
pub type Listen = Listener<Svc>;
/// A request–response client asking `Q`, answered with `A`.
pub type Client<Q, A> = iceoryx2::port::client::Client<Svc, Q, (), A, ()>;
/// A request awaiting its answers.
pub type Pending<Q, A> = iceoryx2::pending_response::PendingResponse<Svc, Q, (), A, ()>;

/// How long a process waits for a service another process is creating.
pub const CREATION_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(10);

/// The iceoryx2 configuration of the set under `prefix`: its own file-name
/// prefix (so sets never meet) and [`CREATION_TIMEOUT`].
pub fn config_for(prefix: &str) -> Result<Config, IpcError> {
    // The built-in defaults, not `Config::global_config()`: that looks for a
    // config file and warns on every start when there is none; the set's
    // settings are its prefix and the port limits below.
    let mut config = Config::default();
    let domain = format!("{}_", sanitize(prefix));
    config.global.prefix = FileName::new(domain.as_bytes())
        .map_err(IpcError::name("prefix (as a file name)", prefix))?;
    // The set's processes start together and open or create the same
    // services; iceoryx2 gives up on one another process is still creating
    // after `creation_timeout` (default 1 s), counted from before its first
    // try. On a loaded 2-core machine one round took longer than that, and a
    // plant failed to start with `DoesNotExist` (CI, lockstep test). A
    // creator that died mid-creation is still reported, later.
    config.global.creation_timeout = CREATION_TIMEOUT;
    Ok(config)
}

mod set_lock;
pub use set_lock::{SetLock, SetLockError};
mod error;
pub use error::IpcError;

/// The directory of the prefixes' lock files ([`SetLock`]): iceoryx2's
/// root (`/tmp/iceoryx2`).
pub fn lock_dir() -> std::path::PathBuf {
    std::path::PathBuf::from(Config::default().global.root_path().to_string())
}

/// Characters allowed in a domain prefix; others become `_`.
fn sanitize(prefix: &str) -> String {
    prefix
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// A node of the set, with the prefix it serves under.
pub struct SetNode {
    /// The iceoryx2 node.
    pub node: Node<Svc>,
    /// The set's prefix.
    pub prefix: String,
    /// The node of the semaphore-woken events, made on first use.
    semaphore_node: std::cell::OnceCell<Node<semaphore::SemaphoreService>>,
}

impl std::fmt::Debug for SetNode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SetNode")
            .field("prefix", &self.prefix)
            .finish()
    }
}

/// Limits of every pub-sub service of the set: several publishers may open
/// a topic (so a second estimator can be detected rather than mixed), a few
/// observers may subscribe.
const MAX_PUBLISHERS: usize = 8;
const MAX_SUBSCRIBERS: usize = 8;
const MAX_NODES: usize = 16;
/// Samples a subscriber keeps: 256, 256 ms at 1 kHz. Every receiver drains
/// its subscriber and checks every sample, so a stalled receiver finds the
/// samples of the stall when it runs again (as an IMU driver's FIFO would
/// keep them) and refuses or counts each one: a sample lost to an overflow
/// could be neither. The control topics act on the newest of them.
const SUBSCRIBER_BUFFER: usize = 256;
/// A recorder's buffer: 256 samples, 256 ms at 1 kHz between its looks.
pub const RECORDER_BUFFER: usize = SUBSCRIBER_BUFFER;

impl SetNode {
    /// A node named `name` under `prefix`; the resources of dead nodes of
    /// the prefix are removed first.
    pub fn new(prefix: &str, name: &str) -> Result<Self, IpcError> {
        let config = config_for(prefix)?;
        let node = NodeBuilder::new()
            .name(&NodeName::new(name).map_err(IpcError::name("node name", name))?)
            .config(&config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Svc>()
            .map_err(IpcError::refused(
                "creating the iceoryx2 node",
                &format!("{prefix}/{name}"),
            ))?;
        restrict_global_counter(prefix);
        // A process restarted by systemd (no launcher to do it) finds its
        // dead predecessor's resources: remove them before opening ports.
        let _ = cleanup_dead_nodes(prefix);
        Ok(Self {
            node,
            prefix: prefix.to_string(),
            semaphore_node: std::cell::OnceCell::new(),
        })
    }

    /// [`Self::new`] for a process of which a set has one only (a driver of
    /// hardware): refused, naming its PID, while another process of that
    /// name is alive on `prefix`. The check follows this node's creation,
    /// so of two started at once neither drives.
    pub fn sole(prefix: &str, name: &str) -> Result<Self, IpcError> {
        let node = Self::new(prefix, name)?;
        let me = std::process::id();
        let others: Vec<u32> = alive_nodes_named(prefix, name)?
            .into_iter()
            .filter(|&pid| pid != me)
            .collect();
        if let Some(pid) = others.first() {
            return Err(IpcError::NotSole {
                name: name.to_string(),
                pid: *pid,
                prefix: prefix.to_string(),
            });
        }
        Ok(node)
    }

    fn name(&self, topic: &str) -> Result<ServiceName, IpcError> {
        let full = service_name(&self.prefix, topic);
        ServiceName::new(&full).map_err(IpcError::name("service name", &full))
    }

    /// The pub-sub service of `T` on `topic`, opened with the set's limits.
    fn pubsub<T: std::fmt::Debug + ZeroCopySend + Copy + 'static>(
        &self,
        topic: &str,
    ) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, T, ()>, IpcError>
    {
        self.node
            .service_builder(&self.name(topic)?)
            .publish_subscribe::<T>()
            .history_size(1)
            .subscriber_max_buffer_size(RECORDER_BUFFER)
            .max_publishers(MAX_PUBLISHERS)
            .max_subscribers(MAX_SUBSCRIBERS)
            .max_nodes(MAX_NODES)
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(IpcError::refused("opening service", topic))
    }

    /// A publisher of `T` on `topic` (history 1: a late subscriber gets the last sample).
    pub fn publisher<T: std::fmt::Debug + ZeroCopySend + Copy + 'static>(
        &self,
        topic: &str,
    ) -> Result<Publisher<Svc, T, ()>, IpcError> {
        self.pubsub::<T>(topic)?
            .publisher_builder()
            .create()
            .map_err(IpcError::refused("creating publisher on", topic))
    }

    /// Publishers and subscribers connected to the service of `topic` now.
    pub fn port_counts<T: std::fmt::Debug + ZeroCopySend + Copy + 'static>(
        &self,
        topic: &str,
    ) -> Result<(usize, usize), IpcError> {
        let s = self.pubsub::<T>(topic)?;
        let d = s.dynamic_config();
        Ok((d.number_of_publishers(), d.number_of_subscribers()))
    }

    /// A subscriber of `T` on `topic`.
    pub fn subscriber<T: std::fmt::Debug + ZeroCopySend + Copy + 'static>(
        &self,
        topic: &str,
    ) -> Result<Subscriber<Svc, T, ()>, IpcError> {
        self.pubsub::<T>(topic)?
            .subscriber_builder()
            .buffer_size(SUBSCRIBER_BUFFER)
            .create()
            .map_err(IpcError::refused("creating subscriber on", topic))
    }

    /// A subscriber of `T` on `topic` keeping [`RECORDER_BUFFER`] samples.
    pub fn recording_subscriber<T: std::fmt::Debug + ZeroCopySend + Copy + 'static>(
        &self,
        topic: &str,
    ) -> Result<Subscriber<Svc, T, ()>, IpcError> {
        self.pubsub::<T>(topic)?
            .subscriber_builder()
            .buffer_size(RECORDER_BUFFER)
            .create()
            .map_err(IpcError::refused("creating subscriber on", topic))
    }

    fn event(
        &self,
        topic: &str,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<Svc>, IpcError> {
        self.node
            .service_builder(&self.name(topic)?)
            .event()
            .max_notifiers(MAX_PUBLISHERS)
            .max_listeners(MAX_SUBSCRIBERS)
            .max_nodes(MAX_NODES)
            .open_or_create()
            .map_err(IpcError::refused("opening event service", topic))
    }

    /// A notifier on the event service of `topic`.
    pub fn notifier(&self, topic: &str) -> Result<Notifier<Svc>, IpcError> {
        self.event(topic)?
            .notifier_builder()
            .create()
            .map_err(IpcError::refused("creating notifier on", topic))
    }

    /// A listener on the event service of `topic`.
    pub fn listener(&self, topic: &str) -> Result<Listener<Svc>, IpcError> {
        self.event(topic)?
            .listener_builder()
            .create()
            .map_err(IpcError::refused("creating listener on", topic))
    }

    fn semaphore_event(
        &self,
        topic: &str,
    ) -> Result<
        iceoryx2::service::port_factory::event::PortFactory<semaphore::SemaphoreService>,
        IpcError,
    > {
        let node = match self.semaphore_node.get() {
            Some(n) => n,
            None => {
                let n = NodeBuilder::new()
                    .config(&config_for(&self.prefix)?)
                    .signal_handling_mode(SignalHandlingMode::Disabled)
                    .create::<semaphore::SemaphoreService>()
                    .map_err(IpcError::refused(
                        "creating the semaphore-event node",
                        &self.prefix,
                    ))?;
                self.semaphore_node.get_or_init(|| n)
            }
        };
        // Its own service name: a socket-event port of the same topic
        // (another flavour's process, by mistake) never opens it.
        let name = self.name(&format!("{topic}/semaphore-event"))?;
        node.service_builder(&name)
            .event()
            .max_notifiers(MAX_PUBLISHERS)
            .max_listeners(MAX_SUBSCRIBERS)
            .max_nodes(MAX_NODES)
            .open_or_create()
            .map_err(IpcError::refused("opening semaphore event service", topic))
    }

    /// A notifier of one of the chain's events (IMU sample, estimate,
    /// wrench request) in the deployment's flavour.
    pub fn chain_notifier(&self, topic: &str, kind: EventKind) -> Result<ChainNotify, IpcError> {
        Ok(match kind {
            EventKind::Socket => ChainNotify::Socket(self.notifier(topic)?),
            EventKind::Semaphore => ChainNotify::Semaphore(
                self.semaphore_event(topic)?
                    .notifier_builder()
                    .create()
                    .map_err(IpcError::refused("creating notifier on", topic))?,
            ),
        })
    }

    /// A listener of one of the chain's events in the deployment's flavour,
    /// for the calling thread (a semaphore listener's deadline timer
    /// signals this thread).
    pub fn chain_listener(&self, topic: &str, kind: EventKind) -> Result<ChainListen, IpcError> {
        Ok(match kind {
            EventKind::Socket => ChainListen::Socket(self.listener(topic)?),
            EventKind::Semaphore => ChainListen::Semaphore {
                listener: self
                    .semaphore_event(topic)?
                    .listener_builder()
                    .create()
                    .map_err(IpcError::refused("creating listener on", topic))?,
                timer: semaphore::WatchdogTimer::for_this_thread()?,
            },
        })
    }

    /// The request–response service of `topic`.
    pub fn request_response<Q, A>(
        &self,
        topic: &str,
    ) -> Result<
        iceoryx2::service::port_factory::request_response::PortFactory<Svc, Q, (), A, ()>,
        IpcError,
    >
    where
        Q: std::fmt::Debug + ZeroCopySend + Copy + 'static,
        A: std::fmt::Debug + ZeroCopySend + Copy + 'static,
    {
        self.node
            .service_builder(&self.name(topic)?)
            .request_response::<Q, A>()
            .max_clients(MAX_SUBSCRIBERS)
            .max_servers(2)
            .max_nodes(MAX_NODES)
            .max_active_requests_per_client(4)
            .max_response_buffer_size(2)
            .enable_safe_overflow_for_requests(true)
            .enable_safe_overflow_for_responses(true)
            .open_or_create()
            .map_err(IpcError::refused("opening request-response service", topic))
    }
}

/// Delivers the publisher's history to subscribers that connected since its
/// last send (iceoryx2 connects them on the publisher's next operation): a
/// late joiner — an estimator started after the plant's last sample — gets it.
pub fn deliver_history<T: std::fmt::Debug + ZeroCopySend + Copy + 'static>(p: &Pub<T>) {
    use iceoryx2::port::update_connections::UpdateConnections;
    let _ = p.update_connections();
}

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

/// Removes the resources of dead nodes under `prefix` (iceoryx2's dead-node
/// cleanup). Returns how many dead nodes were cleaned.
pub fn cleanup_dead_nodes(prefix: &str) -> Result<usize, IpcError> {
    let config = config_for(prefix)?;
    let mut cleaned = 0;
    Node::<Svc>::list(&config, |state| {
        if let NodeState::Dead(view) = state
            && view.try_remove_stale_resources().is_ok()
        {
            cleaned += 1;
        }
        CallbackProgression::Continue
    })
    .map_err(IpcError::refused("listing the nodes of", prefix))?;
    Ok(cleaned)
}

/// Number of nodes of the set that are alive under `prefix`.
pub fn alive_nodes(prefix: &str) -> Result<usize, IpcError> {
    let config = config_for(prefix)?;
    let mut n = 0;
    Node::<Svc>::list(&config, |state| {
        if let NodeState::Alive(_) = state {
            n += 1;
        }
        CallbackProgression::Continue
    })
    .map_err(IpcError::refused("listing the nodes of", prefix))?;
    Ok(n)
}

/// The PIDs of the alive nodes of `prefix` named `name`.
pub fn alive_nodes_named(prefix: &str, name: &str) -> Result<Vec<u32>, IpcError> {
    let config = config_for(prefix)?;
    let mut pids = Vec::new();
    Node::<Svc>::list(&config, |state| {
        if let NodeState::Alive(view) = state
            && let Some(d) = view.details()
            && d.name().as_str() == name
        {
            pids.push(u32::try_from(d.process_id().value()).unwrap_or(0));
        }
        CallbackProgression::Continue
    })
    .map_err(IpcError::refused("listing the nodes of", prefix))?;
    Ok(pids)
}

/// What lives on a prefix: the launcher holding its [`SetLock`] and the
/// iceoryx2 nodes alive in its domain (a set under systemd has no launcher).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LiveSet {
    /// The PID of the launcher holding the prefix, if one does.
    pub launcher: Option<u32>,
    /// Alive iceoryx2 nodes of the prefix (count).
    pub nodes: usize,
}

impl LiveSet {
    /// What lives on `prefix` now (reads only: takes no lock, opens no node).
    pub fn of(prefix: &str) -> Self {
        Self {
            launcher: SetLock::holder(&lock_dir(), prefix),
            nodes: alive_nodes(prefix).unwrap_or(0),
        }
    }

    /// Whether anything of a set runs there.
    pub fn is_live(&self) -> bool {
        self.launcher.is_some() || self.nodes > 0
    }

    /// For a read-only tool: an error saying the prefix has no live set.
    pub fn require(prefix: &str) -> Result<Self, IpcError> {
        let s = Self::of(prefix);
        if !s.is_live() {
            return Err(IpcError::NoSet {
                prefix: prefix.to_string(),
            });
        }
        Ok(s)
    }

    /// For a publishing tool: an error naming what runs on the prefix, so
    /// that it never joins a live set and feeds its processes.
    pub fn refuse(prefix: &str, what: &str) -> Result<(), IpcError> {
        let s = Self::of(prefix);
        match (s.launcher, s.nodes) {
            (Some(pid), _) => Err(IpcError::Held {
                what: what.to_string(),
                held: SetLockError::Held {
                    prefix: prefix.to_string(),
                    pid,
                },
            }),
            (None, nodes) if nodes > 0 => Err(IpcError::Unheld {
                what: what.to_string(),
                prefix: prefix.to_string(),
                nodes,
            }),
            _ => Ok(()),
        }
    }
}

/// iceoryx2 creates its node counter (`…node.…global_mgmt`, 16 bytes)
/// readable and writable by everyone, so that processes of different users
/// may share a domain; a set's domain is its own user's: every node of
/// rollo's ([`SetNode::new`]), a tool's too, makes it owner-only.
pub fn restrict_global_counter(prefix: &str) {
    use std::os::unix::fs::PermissionsExt;
    for f in leftover_files(prefix) {
        if f.to_string_lossy().ends_with(".global_mgmt") {
            let _ = std::fs::set_permissions(&f, std::fs::Permissions::from_mode(0o600));
        }
    }
}

/// Every file iceoryx2 left for `prefix` under /dev/shm and its root
/// directory (for the "nothing left behind" checks).
pub fn leftover_files(prefix: &str) -> Vec<std::path::PathBuf> {
    let domain = format!("{}_", sanitize(prefix));
    let mut out = Vec::new();
    let config = Config::default();
    let root = std::path::PathBuf::from(config.global.root_path().to_string());
    for dir in [std::path::PathBuf::from("/dev/shm"), root] {
        walk(&dir, &domain, &mut out);
    }
    out
}

fn walk(dir: &std::path::Path, domain: &str, out: &mut Vec<std::path::PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        let name = e.file_name().to_string_lossy().to_string();
        if p.is_dir() {
            walk(&p, domain, out);
        } else if name.starts_with(domain) {
            out.push(p);
        }
    }
}
