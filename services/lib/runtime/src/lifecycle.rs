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

/// Loads the run file and runs the service (used by the service binaries
/// and by `rollo service NAME`).
pub fn run_service(
    name: &str,
    path: &std::path::Path,
    run: fn(&crate::config::RunConfig) -> Result<()>,
) -> std::process::ExitCode {
    install_signal_handlers();
    let result = crate::config::RunConfig::load(path).and_then(|cfg| run(&cfg));
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("rollo-{name}: error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
