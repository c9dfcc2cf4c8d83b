//! How a process of the set starts and stops.
//!
//! 1. It sets up its ports, then prints `READY <name> <pid>` on stdout.
//! 2. The launcher, once every process is ready, writes `START <epoch_ns>` on
//!    its stdin: the common time origin of the fixed-rate loops.
//! 3. SIGTERM or SIGINT sets [`TERMINATE`] and makes the process's
//!    termination descriptor ([`termination_fd`], an eventfd) readable;
//!    every blocking wait of the set polls that descriptor with its own, so
//!    it wakes at once — without a timeout to look again — and the process
//!    writes its results and exits 0.

use std::io::{BufRead, Write};
use std::os::fd::BorrowedFd;
use std::sync::atomic::{AtomicBool, AtomicI32, AtomicU64, Ordering};

/// Set by SIGTERM/SIGINT.
pub static TERMINATE: AtomicBool = AtomicBool::new(false);

/// The eventfd that becomes readable on termination (-1 before
/// [`install_signal_handlers`]). Never drained: termination is final, and
/// every later wait returns at once.
static TERMINATION_FD: AtomicI32 = AtomicI32::new(-1);

/// The signal that requested termination (0: none, or asked for in code).
static TERMINATION_SIGNAL: AtomicI32 = AtomicI32::new(0);

/// When termination was first requested (CLOCK_MONOTONIC ns; 0: not yet).
static TERMINATION_NS: AtomicU64 = AtomicU64::new(0);

extern "C" fn on_signal(sig: libc::c_int) {
    // The first signal is the one that ended the run.
    let _ = TERMINATION_SIGNAL.compare_exchange(0, sig, Ordering::SeqCst, Ordering::SeqCst);
    request_termination();
}

/// The signal that requested termination: `SIGINT` (Ctrl-C) or `SIGTERM`
/// (a service manager's stop); `None` before it, or when the process asked
/// for it itself ([`request_termination`]).
pub fn termination_signal() -> Option<&'static str> {
    match TERMINATION_SIGNAL.load(Ordering::SeqCst) {
        libc::SIGINT => Some("SIGINT"),
        libc::SIGTERM => Some("SIGTERM"),
        _ => None,
    }
}

/// Sets [`TERMINATE`] and wakes every wait on [`termination_fd`]
/// (async-signal-safe: `clock_gettime(2)`, atomic stores and a `write(2)`).
pub fn request_termination() {
    let _ = TERMINATION_NS.compare_exchange(
        0,
        crate::clock::now_ns(),
        Ordering::SeqCst,
        Ordering::SeqCst,
    );
    TERMINATE.store(true, Ordering::SeqCst);
    let fd = TERMINATION_FD.load(Ordering::SeqCst);
    if fd >= 0 {
        let one = 1u64;
        // SAFETY: writing 8 bytes from a live u64 to an eventfd this process owns.
        #[allow(unsafe_code)]
        unsafe {
            libc::write(fd, (&raw const one).cast(), 8);
        }
    }
    crate::ipc::semaphore::wake_waiter_for_termination();
}

/// When termination was first requested (CLOCK_MONOTONIC ns), if it was:
/// how long a stop took is measured from here.
pub fn termination_requested_ns() -> Option<u64> {
    Some(TERMINATION_NS.load(Ordering::SeqCst)).filter(|&t| t > 0)
}

/// The descriptor that becomes readable once termination is requested, for
/// a blocking wait to poll with its own (none before
/// [`install_signal_handlers`]).
pub fn termination_fd() -> Option<BorrowedFd<'static>> {
    let fd = TERMINATION_FD.load(Ordering::SeqCst);
    // SAFETY: the eventfd is created once and never closed: it lives as long as the process.
    #[allow(unsafe_code)]
    (fd >= 0).then(|| unsafe { BorrowedFd::borrow_raw(fd) })
}

/// Blocks until termination is requested (a `poll(2)` on
/// [`termination_fd`], no periodic wake-up).
pub fn wait_for_termination() {
    while !terminating() {
        let Some(fd) = termination_fd() else {
            // No descriptor (eventfd refused at start): the signal still
            // interrupts the sleep.
            std::thread::sleep(std::time::Duration::from_secs(3600));
            continue;
        };
        let mut fds = [rustix::event::PollFd::new(
            &fd,
            rustix::event::PollFlags::IN,
        )];
        let _ = rustix::event::poll(&mut fds, None);
    }
}

/// Installs the SIGTERM/SIGINT handler (without SA_RESTART, so blocking
/// calls return EINTR) and creates the termination descriptor.
pub fn install_signal_handlers() {
    if TERMINATION_FD.load(Ordering::SeqCst) < 0 {
        // SAFETY: eventfd(2) with constant flags; the descriptor is kept for the process's life.
        #[allow(unsafe_code)]
        let fd = unsafe { libc::eventfd(0, libc::EFD_CLOEXEC | libc::EFD_NONBLOCK) };
        if fd >= 0 {
            TERMINATION_FD.store(fd, Ordering::SeqCst);
        } else {
            eprintln!(
                "eventfd refused ({}): waits will not wake on termination",
                std::io::Error::last_os_error()
            );
        }
    }
    // SAFETY: sigaction with a handler that only stores to an atomic and
    // writes to an eventfd, both async-signal-safe.
    #[allow(unsafe_code)]
    unsafe {
        let mut sa: libc::sigaction = std::mem::zeroed();
        sa.sa_sigaction = on_signal as *const () as usize;
        libc::sigemptyset(&mut sa.sa_mask);
        sa.sa_flags = 0;
        libc::sigaction(libc::SIGTERM, &sa, std::ptr::null_mut());
        libc::sigaction(libc::SIGINT, &sa, std::ptr::null_mut());
    }
}

/// True once termination was requested.
pub fn terminating() -> bool {
    TERMINATE.load(Ordering::Relaxed)
}

/// Announces readiness and blocks until the launcher's `START <epoch_ns>`.
/// Returns the epoch (ns, CLOCK_MONOTONIC). A process started by hand (stdin
/// a terminal or closed) starts at once with epoch = now + 10 ms.
pub fn ready_and_wait_for_start(name: &str) -> Result<u64, StartError> {
    let mut out = std::io::stdout().lock();
    writeln!(out, "READY {name} {}", std::process::id())
        .and_then(|()| out.flush())
        .map_err(StartError::Ready)?;
    drop(out);
    let mut line = String::new();
    let n = std::io::stdin()
        .lock()
        .read_line(&mut line)
        .map_err(StartError::Read)?;
    if n == 0 {
        return Ok(crate::clock::now_ns() + 10_000_000);
    }
    let line = line.trim();
    match line.split_once(' ') {
        Some(("START", epoch)) => epoch
            .trim()
            .parse()
            .map_err(|_| StartError::BadLine(line.to_string())),
        _ if line == "START" => Ok(crate::clock::now_ns() + 10_000_000),
        _ => Err(StartError::BadLine(line.to_string())),
    }
}

/// Why a process could not take part in the launcher's start.
#[derive(Debug, thiserror::Error)]
pub enum StartError {
    /// `READY` could not be written to stdout.
    #[error("announcing READY on stdout: {0}")]
    Ready(#[source] std::io::Error),
    /// stdin could not be read.
    #[error("reading START from stdin: {0}")]
    Read(#[source] std::io::Error),
    /// The line read was not `START <epoch_ns>`.
    #[error("expected `START <epoch_ns>` on stdin, got `{0}`")]
    BadLine(String),
}

/// The environment variable through which the launcher gives the
/// processes it starts its PID.
pub const LAUNCHER_PID_ENV: &str = "ROLLO_LAUNCHER_PID";

/// The environment variable the launcher sets (to `1`) for a process it
/// restarts after a death: what the dead one left (a recording, a plant's
/// state) is kept, not overwritten.
pub const RESTARTED_ENV: &str = "ROLLO_RESTARTED";

/// True for a process the launcher restarted after a death.
pub fn restarted() -> bool {
    std::env::var_os(RESTARTED_ENV).is_some_and(|v| v == "1")
}

fn launcher_pid() -> Option<i32> {
    std::env::var(LAUNCHER_PID_ENV).ok()?.parse().ok()
}

/// True when a launcher started this process (`rollo up`), not a person
/// or systemd.
pub fn launched() -> bool {
    launcher_pid().is_some()
}

/// True when this process was started by a launcher that is gone.
pub fn launcher_gone() -> bool {
    launcher_pid()
        .is_some_and(|pid| rustix::process::getppid().map(|p| p.as_raw_pid()) != Some(pid))
}

/// For a process the launcher started: the kernel sends it SIGTERM when the
/// launcher dies (`PR_SET_PDEATHSIG`), so it goes through its normal stop —
/// its safe behaviour, its results written — instead of running on
/// unsupervised; a launcher already gone stops it at once. Without a
/// launcher (by hand, systemd) nothing changes.
pub fn follow_launcher() {
    if launcher_pid().is_none() {
        return;
    }
    if let Err(e) =
        rustix::process::set_parent_process_death_signal(Some(rustix::process::Signal::TERM))
    {
        eprintln!("PR_SET_PDEATHSIG refused: {e}");
    }
    if launcher_gone() {
        request_termination();
    }
}

/// After a run whose launcher died: the dead nodes' resources (the
/// launcher's among them) are removed and, once no node of the set is
/// alive, every file of the prefix — nobody else is left to do it.
pub fn clean_up_after_launcher(prefix: &str) {
    let _ = crate::ipc::cleanup_dead_nodes(prefix);
    if crate::ipc::alive_nodes(prefix).is_ok_and(|n| n == 0) {
        for f in crate::ipc::leftover_files(prefix) {
            let _ = std::fs::remove_file(f);
        }
    }
}
