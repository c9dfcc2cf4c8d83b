//! `rollo run-file`: the run file of a set started by hand or by systemd.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use rollo_runtime::config::RunConfig;
use rollo_runtime::scenario::ScenarioConfig;

use super::options::load_deployment;

/// Writes the run file a set started by hand or by systemd reads
/// (`rollo run-file`): the deployment `config` (default `deploy/sim.toml`),
/// the scenario, the prefix. Returns its path (`out/run.toml`).
pub fn write_run_file(
    config: Option<&Path>,
    scenario: &str,
    prefix: &str,
    out: &Path,
    duration_s: f64,
) -> Result<PathBuf> {
    let deployment = load_deployment(config)?;
    let preset = super::options::scenario_preset(scenario)?;
    let scenario_cfg = ScenarioConfig::from_scenario(&preset)
        .with_overrides(None, &[format!("duration={duration_s:?}")])?;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let out = out.canonicalize()?;
    let run = RunConfig {
        prefix: prefix.into(),
        out_dir: out.clone(),
        lockstep: false,
        duration_s,
        scenario_name: scenario.into(),
        deployment,
        scenario: scenario_cfg,
    };
    run.scenario()?;
    let path = out.join("run.toml");
    run.save(&path)?;
    Ok(path)
}
