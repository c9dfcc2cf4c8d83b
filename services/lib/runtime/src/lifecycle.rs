//! How a process of the set starts and stops.
//!
//! 1. It sets up its ports, then prints `READY <name> <pid>` on stdout.
//! 2. The launcher, once every process is ready, writes `START <epoch_ns>` on
//!    its stdin: the common time origin of the fixed-rate loops.
//! 3. SIGTERM or SIGINT sets [`TERMINATE`]; every blocking wait of the set
//!    wakes within its timeout, sees it and returns, and the process writes
//!    its results and exits 0.

use std::io::{BufRead, Write};
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Context, Result, bail};

/// Set by SIGTERM/SIGINT.
pub static TERMINATE: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    TERMINATE.store(true, Ordering::Relaxed);
}

/// Installs the SIGTERM/SIGINT handler (without SA_RESTART, so blocking
/// calls return EINTR and the loops notice).
pub fn install_signal_handlers() {
    // SAFETY: sigaction with a handler that only stores to an atomic, which is async-signal-safe.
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
pub fn ready_and_wait_for_start(name: &str) -> Result<u64> {
    let mut out = std::io::stdout().lock();
    writeln!(out, "READY {name} {}", std::process::id())?;
    out.flush()?;
    drop(out);
    let mut line = String::new();
    let n = std::io::stdin()
        .lock()
        .read_line(&mut line)
        .context("reading START from stdin")?;
    if n == 0 {
        return Ok(crate::clock::now_ns() + 10_000_000);
    }
    let line = line.trim();
    match line.split_once(' ') {
        Some(("START", epoch)) => epoch
            .trim()
            .parse()
            .with_context(|| format!("bad START line `{line}`")),
        _ if line == "START" => Ok(crate::clock::now_ns() + 10_000_000),
        _ => bail!("expected `START <epoch_ns>` on stdin, got `{line}`"),
    }
}

/// The `main` of a service binary: `--run RUN.toml`, signal handlers, then
/// `run`; errors are printed with the process name and exit 1.
pub fn service_main(
    name: &str,
    run: fn(&crate::config::RunConfig) -> Result<()>,
) -> std::process::ExitCode {
    let args: Vec<String> = std::env::args().collect();
    let Some(path) = args
        .iter()
        .position(|a| a == "--run")
        .and_then(|i| args.get(i + 1))
    else {
        eprintln!("rollo-{name}: usage: rollo-{name} --run RUN.toml");
        return std::process::ExitCode::from(2);
    };
    run_service(name, std::path::Path::new(path), run)
}

/// The environment variable through which the launcher gives the
/// processes it starts its PID.
pub const LAUNCHER_PID_ENV: &str = "ROLLO_LAUNCHER_PID";

fn launcher_pid() -> Option<i32> {
    std::env::var(LAUNCHER_PID_ENV).ok()?.parse().ok()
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
        TERMINATE.store(true, Ordering::Relaxed);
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

/// Loads the run file and runs the service (used by the service binaries
/// and by `rollo service NAME`).
pub fn run_service(
    name: &str,
    path: &std::path::Path,
    run: fn(&crate::config::RunConfig) -> Result<()>,
) -> std::process::ExitCode {
    install_signal_handlers();
    follow_launcher();
    let result = crate::config::RunConfig::load(path).and_then(|cfg| {
        let r = run(&cfg);
        if launcher_gone() {
            clean_up_after_launcher(&cfg.prefix);
        }
        r
    });
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("rollo-{name}: error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
