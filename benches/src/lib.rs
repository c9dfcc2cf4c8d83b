//! `rollo-bench`: the measurements of the set, apart from the robot's
//! `rollo` binary — the latency benchmark against its references (a bare
//! timer probe and a Unix-socket pipeline, [`bench`], [`reference`]), the
//! soak ([`soak`]), the crash soak ([`crash_soak`]), the CPU hog of the loaded runs, and the permission
//! test's intruder. The binary also speaks every `rollo` command, because
//! the benchmark starts the set's processes from its own executable.

pub mod bench;
pub mod crash_soak;
pub mod gateway;
pub mod reference;
pub mod soak;
pub mod wake_chain;
pub mod wake_stress;

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::{Args, Parser, Subcommand};

/// The set's benchmarks, and every command of `rollo`.
#[derive(Debug, Parser)]
#[command(name = "rollo-bench", version, about)]
pub struct Cli {
    /// What to run.
    #[command(subcommand)]
    pub command: Command,
}

/// The benchmark's commands, then the robot's.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// The latency benchmark: the set against a bare timer probe and a
    /// Unix-socket pipeline, idle and loaded; pinning plans; a rate sweep.
    Bench(BenchArgs),
    /// The set in real time for a long run (default an hour), sampling
    /// resident memory, file descriptors and /dev/shm entries.
    Soak(SoakArgs),
    /// 100 crash cycles: one real-time run with the recorder, the live view
    /// and the gateway attached, under the bench's CPU load, in which a
    /// random process is killed (SIGKILL) at a random time again and again;
    /// detection, safe output and control-back percentiles, the launcher's
    /// memory and descriptors, files left, and every recorded rotor command
    /// checked. Needs `rollo-gateway` beside this executable.
    CrashSoak(CrashSoakArgs),
    /// The gateway's cost to the chain: the set without the gateway, with
    /// it and a far client, and with the far client stalled (the link
    /// cut), alternated; with the telemetry latency across the link. Needs
    /// `rollo-gateway` beside this executable (`cargo build --release -p
    /// rollo-gateway`). (Not `gateway`: that is rollo's own command.)
    GatewayCost(GatewayBenchArgs),
    /// The lost wake-up stress: a notifier on core 0 as fast as it can, a
    /// listener on core 1 with a 20 ms deadline; counts the waits that ran
    /// to their deadline with a sample pending, with the set's wait helper
    /// and with the poll-first helper it replaced, one after the other.
    WakeStress {
        /// Notifications per run.
        #[arg(long, default_value_t = 10_000_000)]
        notifications: u64,
        /// Rounds (each: the set's helper, then the old one).
        #[arg(long, default_value_t = 1)]
        rounds: u32,
    },
    /// Publish rotor commands on a set's prefix (the permission test's
    /// intruder): opens the rotor-command service as a publisher and sends
    /// `count` commands of `thrust` N on every rotor; fails if it may not.
    PublishRotors(PublishRotorsArgs),
    /// A CPU hog on one core (the benchmark's load).
    #[command(hide = true)]
    Hog {
        /// Core to spin on.
        #[arg(long)]
        core: usize,
    },
    /// One stage of the socket pipeline (the benchmark's reference).
    #[command(hide = true)]
    ReferenceStage {
        /// plant, estimator, controller or allocator.
        name: String,
        /// The run file.
        #[arg(long)]
        run: PathBuf,
        /// The socket folder.
        #[arg(long)]
        dir: PathBuf,
    },
    /// One stage of the wake-up chain probe (the benchmark's reference).
    #[command(hide = true)]
    WakeStage {
        /// plant, estimator, controller or allocator.
        name: String,
        /// socket or semaphore.
        #[arg(long)]
        events: String,
        /// The run file.
        #[arg(long)]
        run: PathBuf,
    },
    /// The bare timer probe (the benchmark's reference).
    #[command(hide = true)]
    ReferenceProbe {
        /// The run file.
        #[arg(long)]
        run: PathBuf,
    },
    /// Every command of `rollo`.
    #[command(flatten)]
    Rollo(Box<rollo::Command>),
}

/// Arguments of `rollo-bench bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Seconds per run of the main comparison (6 runs: probe, set, sockets; idle and loaded).
    #[arg(long, default_value_t = 60.0)]
    pub duration: f64,
    /// Seconds per run of the plan comparison and the rate sweep (8 runs).
    #[arg(long, default_value_t = 15.0)]
    pub compare_duration: f64,
    /// Scenario.
    #[arg(long, default_value = "paper-trajectory")]
    pub scenario: String,
    /// Output folder; default a fresh one under ./runs.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Only the main comparison (no plans, no rate sweep).
    #[arg(long)]
    pub main_only: bool,
}

/// Arguments of `rollo-bench gateway-cost`.
#[derive(Debug, Args)]
pub struct GatewayBenchArgs {
    /// Seconds per run (3 runs a round).
    #[arg(long, default_value_t = 20.0)]
    pub duration: f64,
    /// Rounds.
    #[arg(long, default_value_t = 2)]
    pub rounds: u32,
    /// Scenario.
    #[arg(long, default_value = "paper-trajectory")]
    pub scenario: String,
    /// Output folder; default a fresh one under ./runs.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Arguments of `rollo-bench soak`.
#[derive(Debug, Args)]
pub struct SoakArgs {
    /// Run length (s).
    #[arg(long, default_value_t = 3600.0)]
    pub duration: f64,
    /// Sampling interval (s).
    #[arg(long, default_value_t = 10.0)]
    pub interval: f64,
    /// Warm-up (s): growth is measured from the first sample after it.
    #[arg(long, default_value_t = 30.0)]
    pub warmup: f64,
    /// Scenario.
    #[arg(long, default_value = "paper-trajectory")]
    pub scenario: String,
    /// Output folder; default a fresh one under ./runs.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Without the CPU hogs.
    #[arg(long)]
    pub idle: bool,
    /// The set alone: no recorder, live view or gateway, and no far clients.
    #[arg(long)]
    pub alone: bool,
}

/// Arguments of `rollo-bench crash-soak`.
#[derive(Debug, Args)]
pub struct CrashSoakArgs {
    /// Kills (count).
    #[arg(long, default_value_t = 100)]
    pub kills: usize,
    /// Seed of the victims and the times.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Scenario (bounded rotors: the recorded commands are checked against them).
    #[arg(long, default_value = "robot-trajectory")]
    pub scenario: String,
    /// Without the CPU hogs.
    #[arg(long)]
    pub idle: bool,
    /// Output folder; default a fresh one under ./runs.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Arguments of `rollo-bench publish-rotors`.
#[derive(Debug, Args)]
pub struct PublishRotorsArgs {
    /// The set's prefix.
    #[arg(long)]
    pub prefix: String,
    /// Commands to send.
    #[arg(long, default_value_t = 100)]
    pub count: u64,
    /// Thrust of every rotor (N).
    #[arg(long, default_value_t = 1.0)]
    pub thrust: f64,
    /// Publish into a live set, as an intruder would (what the permission
    /// test does); without it a live prefix is refused, naming its set.
    #[arg(long)]
    pub into_live_set: bool,
}

/// Entry point of `rollo-bench`.
pub fn main_entry() -> ExitCode {
    rollo::exit_code(run(Cli::parse().command))
}

/// Runs a command.
pub fn run(command: Command) -> Result<()> {
    match command {
        Command::Bench(a) => {
            bench::bench(&bench::BenchOptions {
                duration: a.duration,
                compare_duration: a.compare_duration,
                scenario: a.scenario,
                out: a.out.unwrap_or_else(|| rollo::sim::fresh_out_dir("bench")),
                main_only: a.main_only,
            })?;
            Ok(())
        }
        Command::Soak(a) => {
            let r = soak::soak(&soak::SoakOptions {
                duration_s: a.duration,
                interval_s: a.interval,
                warmup_s: a.warmup,
                scenario: a.scenario,
                out: a.out.unwrap_or_else(|| rollo::sim::fresh_out_dir("soak")),
                loaded: !a.idle,
                attached: !a.alone,
            })?;
            soak::print(&r);
            Ok(())
        }
        Command::CrashSoak(a) => {
            let r = crash_soak::crash_soak(&crash_soak::CrashSoakOptions {
                kills: a.kills,
                seed: a.seed,
                scenario: a.scenario,
                loaded: !a.idle,
                out: a
                    .out
                    .unwrap_or_else(|| rollo::sim::fresh_out_dir("crash-soak")),
            })?;
            crash_soak::print(&r);
            Ok(())
        }
        Command::GatewayCost(a) => {
            let rows = gateway::gateway_bench(&gateway::GatewayBenchOptions {
                duration: a.duration,
                rounds: a.rounds,
                scenario: a.scenario,
                out: a
                    .out
                    .unwrap_or_else(|| rollo::sim::fresh_out_dir("gateway-bench")),
            })?;
            gateway::print(&rows);
            Ok(())
        }
        Command::PublishRotors(a) => publish_rotors(&a),
        Command::WakeStress {
            notifications,
            rounds,
        } => {
            use wake_stress::Helper;
            for k in 0..rounds {
                for helper in [Helper::Checked, Helper::PollFirst] {
                    let prefix = format!("wakestress{}x{k}{helper:?}", std::process::id());
                    let r = wake_stress::run(&prefix, helper, notifications)?;
                    wake_stress::print(helper, &r);
                }
            }
            Ok(())
        }
        Command::Hog { core } => reference::run_hog(core),
        Command::ReferenceStage { name, run, dir } => {
            rollo_runtime::lifecycle::install_signal_handlers();
            let cfg = rollo_runtime::config::RunConfig::load(&run)?;
            reference::run_stage(&name, &cfg, &dir)
        }
        Command::WakeStage { name, events, run } => {
            rollo_runtime::lifecycle::install_signal_handlers();
            let cfg = rollo_runtime::config::RunConfig::load(&run)?;
            wake_chain::run_stage(&name, &events, &cfg)
        }
        Command::ReferenceProbe { run } => {
            rollo_runtime::lifecycle::install_signal_handlers();
            let cfg = rollo_runtime::config::RunConfig::load(&run)?;
            reference::run_probe(&cfg)
        }
        Command::Rollo(c) => rollo::run(Some(*c)),
    }
}

/// The intruder: rotor commands on another set's prefix, if it may.
fn publish_rotors(a: &PublishRotorsArgs) -> Result<()> {
    use rollo_interfaces::{Header, RotorCommand, topics};
    use rollo_runtime::clock::now_ns;
    if !a.into_live_set {
        rollo_runtime::ipc::LiveSet::refuse(&a.prefix, "rollo-bench publish-rotors")?;
    }
    let node = rollo_runtime::ipc::SetNode::new(&a.prefix, "intruder")?;
    let p = node.publisher::<RotorCommand>(topics::ROTORS)?;
    let n = node.notifier(topics::ROTORS)?;
    for k in 1..=a.count {
        let now = now_ns();
        p.send_copy(RotorCommand {
            header: Header::new(k, now, now),
            thrust: [a.thrust; 6],
            ..RotorCommand::default()
        })
        .map_err(|e| anyhow::anyhow!("publishing: {e:?}"))?;
        n.notify()
            .map_err(|e| anyhow::anyhow!("notifying: {e:?}"))?;
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
    println!("published {} rotor commands on {}", a.count, a.prefix);
    Ok(())
}
