//! The start-up every process of the set shares, written once: the run
//! file loaded, the process's real-time plan applied, its node opened in
//! the set's domain (a driver's the only one of its name), the start gate,
//! and its results written at the end. A process is a [`Service`]; its
//! `run` gets a [`ProcessContext`] and only turns messages into calls and
//! back.

use std::path::Path;
use std::process::ExitCode;

use crate::config::ConfigError;
use crate::error::FileError;
use crate::ipc::IpcError;
use crate::lifecycle::StartError;

use crate::clock::now_ns;
use crate::config::RunConfig;
use crate::ipc::SetNode;
use crate::lifecycle::{
    clean_up_after_launcher, follow_launcher, install_signal_handlers, launched, launcher_gone,
    ready_and_wait_for_start,
};
use crate::process::{Process, Role};
use crate::results::ServiceResult;
use crate::rt::{LockMode, RealtimeReport};

/// A process of the set.
pub trait Service {
    /// Which process it is.
    const PROCESS: Process;

    /// How its memory is locked, when its plan locks it (default: every
    /// mapping now; a process that maps more than it reads says otherwise).
    fn lock_mode(_cfg: &RunConfig) -> LockMode {
        LockMode::Now
    }

    /// Runs until termination. Its error is the process crate's own (an
    /// `anyhow::Error` there, converted by [`service!`](crate::service!)).
    fn run(ctx: ProcessContext) -> Result<(), RunError>;
}

/// Declares the unit struct `$name`, the [`Service`] of process `$process`
/// whose `run` is the function `$run(&ProcessContext) -> Result<(), E>`
/// for any error `E` that converts into a [`RunError`] (`anyhow::Error`
/// does)
/// (a process with its own [`Service::lock_mode`] implements the trait
/// itself).
#[macro_export]
macro_rules! service {
    ($(#[$doc:meta])* $name:ident, $process:expr, $run:path) => {
        $(#[$doc])*
        pub struct $name;

        impl $crate::service::Service for $name {
            const PROCESS: $crate::process::Process = $process;

            fn run(
                ctx: $crate::service::ProcessContext,
            ) -> ::std::result::Result<(), $crate::service::RunError> {
                $run(&ctx).map_err(::std::convert::Into::into)
            }
        }
    };
}

/// What a process starts from.
pub struct ProcessContext {
    /// Which process this is.
    pub process: Process,
    /// The run file.
    pub cfg: RunConfig,
    /// Its real-time set-up, as applied or refused.
    pub realtime: RealtimeReport,
    /// Its node in the set's domain.
    pub node: SetNode,
    /// When it started (ns, CLOCK_MONOTONIC).
    pub started_ns: u64,
}

impl ProcessContext {
    /// `S`'s start: its plan applied, its node opened (a driver's refused
    /// while another of its name runs on the prefix).
    pub fn open<S: Service>(cfg: RunConfig) -> Result<Self, IpcError> {
        let started_ns = now_ns();
        let process = S::PROCESS;
        let realtime = crate::rt::apply_with(&cfg.deployment.plan(process), S::lock_mode(&cfg));
        let node = match process.role() {
            Role::Driver => SetNode::sole(&cfg.prefix, process.name())?,
            _ => SetNode::new(&cfg.prefix, process.name())?,
        };
        Ok(Self {
            process,
            cfg,
            realtime,
            node,
            started_ns,
        })
    }

    /// Says READY and waits for the launcher's START: the run's epoch (ns).
    pub fn wait_for_start(&self) -> Result<u64, StartError> {
        ready_and_wait_for_start(self.process.name())
    }

    /// An empty result of this process, with its real-time report.
    pub fn result(&self) -> ServiceResult {
        ServiceResult::new(self.process.name(), self.realtime.clone())
    }

    /// Writes `r` into the run folder.
    pub fn write(&self, r: ServiceResult) -> Result<(), FileError> {
        r.write(&self.cfg.out_dir, self.started_ns)
    }
}

/// The `main` of a service binary: `--run RUN.toml`, then
/// [`run_service`].
pub fn service_main<S: Service>() -> ExitCode {
    let name = S::PROCESS.name();
    let args: Vec<String> = std::env::args().collect();
    let Some(path) = args
        .iter()
        .position(|a| a == "--run")
        .and_then(|i| args.get(i + 1))
    else {
        eprintln!("rollo-{name}: usage: rollo-{name} --run RUN.toml");
        return ExitCode::from(2);
    };
    run_service::<S>(Path::new(path))
}

/// Loads the run file at `path` and runs `S` (the service binaries and
/// `rollo service NAME`); an error is printed with the process's name and
/// exits 1.
pub fn run_service<S: Service>(path: &Path) -> ExitCode {
    install_signal_handlers();
    follow_launcher();
    let name = S::PROCESS.name();
    let result = RunConfig::load(path)
        .map_err(ServiceError::Config)
        .and_then(|cfg| {
            let prefix = cfg.prefix.clone();
            let r = ProcessContext::open::<S>(cfg)
                .map_err(ServiceError::Open)
                .and_then(|ctx| S::run(ctx).map_err(ServiceError::Run));
            // A launcher cleans its prefix up after its set; a process
            // without one (its launcher gone, or started by hand or by
            // systemd) that was the last of its prefix leaves nothing
            // behind (iceoryx2 keeps its node counter after the last node).
            if launcher_gone() || !launched() {
                clean_up_after_launcher(&prefix);
            }
            r
        });
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("rollo-{name}: error: {}", chain(&e));
            ExitCode::FAILURE
        }
    }
}

/// A process's own error, whatever its crate uses.
pub type RunError = Box<dyn std::error::Error + Send + Sync>;

/// Why a service stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    /// Its run file was refused.
    #[error(transparent)]
    Config(ConfigError),
    /// Its node could not be opened (or another driver runs).
    #[error(transparent)]
    Open(IpcError),
    /// Its run failed.
    #[error(transparent)]
    Run(RunError),
}

/// `e` and its causes, `: `-separated (as anyhow's `{:#}` prints them),
/// each once: a message that already ends with its cause's is not
/// repeated.
fn chain(e: &dyn std::error::Error) -> String {
    let mut out = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        let m = c.to_string();
        if !out.ends_with(&m) {
            out = format!("{out}: {m}");
        }
        cause = c.source();
    }
    out
}
