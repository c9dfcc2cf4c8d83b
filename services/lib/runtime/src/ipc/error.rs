//! Why a node, a port or a prefix could not be had, as values a caller
//! can match.

use super::SetLockError;

/// What iceoryx2 or the operating system refused, or what lives on a prefix
/// that forbids the step asked for.
#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    /// A prefix, node or service name iceoryx2 does not accept.
    #[error("{what} `{name}` is not usable: {detail}")]
    Name {
        /// `prefix`, `node name`, `service name`.
        what: &'static str,
        /// The name.
        name: String,
        /// iceoryx2's reason.
        detail: String,
    },
    /// iceoryx2 refused to create or open a node, a service or a port.
    #[error("{action} `{name}`: {detail}")]
    Refused {
        /// What was being done: `creating publisher on`, `opening service` …
        action: &'static str,
        /// The topic (or node) it was done on.
        name: String,
        /// iceoryx2's reason.
        detail: String,
    },
    /// A publish or a notify failed.
    #[error("{action}: {detail}")]
    Send {
        /// `publishing`, `notifying`.
        action: &'static str,
        /// iceoryx2's reason.
        detail: String,
    },
    /// An operating-system call failed (the semaphore events' timer).
    #[error("{action}: {source}")]
    Os {
        /// What was being done.
        action: &'static str,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// A process of which a set has one (a driver) already runs there.
    #[error(
        "another `{name}` (PID {pid}) runs on prefix `{prefix}`: a set has one; stop it first, or start this one on another prefix"
    )]
    NotSole {
        /// Its name.
        name: String,
        /// The PID of the one running.
        pid: u32,
        /// The prefix.
        prefix: String,
    },
    /// A read-only tool found no set on the prefix.
    #[error(
        "no live set on prefix `{prefix}`: no launcher holds it and no process of it runs (start one with `rollo up --prefix {prefix}`, or check the prefix: `rollo up` prints it)"
    )]
    NoSet {
        /// The prefix.
        prefix: String,
    },
    /// A publishing tool found a live set on the prefix, held by a launcher.
    #[error("{what}: {held}")]
    Held {
        /// The tool's step refused.
        what: String,
        /// The prefix and its launcher's PID.
        held: SetLockError,
    },
    /// A publishing tool found a live set on the prefix with no launcher.
    #[error(
        "{what}: prefix `{prefix}` has a live set ({nodes} processes, no launcher: systemd?): choose another --prefix, or stop that set first"
    )]
    Unheld {
        /// The tool's step refused.
        what: String,
        /// The prefix.
        prefix: String,
        /// Its alive iceoryx2 nodes.
        nodes: usize,
    },
}

impl IpcError {
    /// An [`IpcError::Refused`], for `map_err` on an iceoryx2 builder.
    pub fn refused<E: std::fmt::Debug>(action: &'static str, name: &str) -> impl FnOnce(E) -> Self {
        let name = name.to_string();
        move |e| Self::Refused {
            action,
            name,
            detail: format!("{e:?}"),
        }
    }

    /// An [`IpcError::Name`].
    pub fn name<E: std::fmt::Debug>(what: &'static str, name: &str) -> impl FnOnce(E) -> Self {
        let name = name.to_string();
        move |e| Self::Name {
            what,
            name,
            detail: format!("{e:?}"),
        }
    }

    /// An [`IpcError::Send`].
    pub fn send<E: std::fmt::Debug>(action: &'static str) -> impl FnOnce(E) -> Self {
        move |e| Self::Send {
            action,
            detail: format!("{e:?}"),
        }
    }
}
