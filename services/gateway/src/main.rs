//! `rollo-gateway --run run.toml`: the set's Zenoh gateway (what `rollo up
//! --gateway` and `rollo gateway` start).

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;

/// The set's Zenoh gateway: relays the deployment's `[gateway]` allow-list.
#[derive(Debug, Parser)]
#[command(name = "rollo-gateway", version)]
struct Cli {
    /// The run file written by `rollo up` (prefix, deployment, run folder).
    #[arg(long)]
    run: PathBuf,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = rollo_runtime::config::RunConfig::load(&cli.run).and_then(|run| {
        rollo_runtime::lifecycle::install_signal_handlers();
        rollo_runtime::lifecycle::follow_launcher();
        rollo_gateway::run(&run)
    });
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("rollo-gateway: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
