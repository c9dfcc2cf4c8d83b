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
mod domain;
pub use domain::{
    LiveSet, alive_nodes, alive_nodes_named, cleanup_dead_nodes, leftover_files,
    restrict_global_counter,
};
mod wait;
pub use wait::{
    ChainListen, ChainNotify, EventKind, MAX_WAIT_FDS, Wake, listener_fd, take_pending,
    timeout_until, wait_chain_until, wait_event, wait_event_until, wait_fds_until,
    wait_listener_until,
};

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
