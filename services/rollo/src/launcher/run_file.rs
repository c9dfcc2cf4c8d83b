//! `rollo run-file`: the run file of a set started by hand or by systemd.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use rollo_runtime::config::RunConfig;
use rollo_runtime::scenario::ScenarioConfig;

use super::options::load_deployment;

/// Writes the run file a set started by hand or by systemd reads
/// (`rollo run-file`): the deployment `config` (default `deploy/sim.toml`),
/// the scenario (default the deployment's), the prefix. Returns its path
/// (`out/run.toml`).
pub fn write_run_file(
    config: Option<&Path>,
    scenario: Option<&str>,
    prefix: &str,
    out: &Path,
    duration_s: f64,
) -> Result<PathBuf> {
    let deployment = load_deployment(config)?;
    let scenario = super::options::scenario_of(scenario, &deployment);
    let preset = super::options::scenario_preset(&scenario)?;
    let scenario_cfg = ScenarioConfig::from_scenario(&preset)
        .with_overrides(None, &[format!("duration={duration_s:?}")])?;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let out = out.canonicalize()?;
    let run = RunConfig {
        prefix: prefix.into(),
        out_dir: out.clone(),
        lockstep: false,
        duration_s,
        scenario_name: scenario,
        deployment,
        scenario: scenario_cfg,
    };
    run.scenario()?;
    let path = out.join("run.toml");
    run.save(&path)?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rollo_model::simulation::Actuation;

    /// The robot's files run the robot preset unless told otherwise: a run
    /// file made from them never asks the paper's unbounded thrusts of
    /// 0–6 N rotors.
    #[test]
    fn a_robot_deployment_runs_the_robot_preset_by_default() {
        let deploy = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy");
        let dir = tempfile::tempdir().unwrap();
        for (file, told, expected) in [
            ("robot.toml", None, "robot-trajectory"),
            ("px4.toml", None, "robot-trajectory"),
            ("sim.toml", None, "paper-trajectory"),
            (
                "robot.toml",
                Some("robot-angular-velocity"),
                "robot-angular-velocity",
            ),
        ] {
            let out = dir.path().join(file).join(told.unwrap_or("default"));
            let path = write_run_file(Some(&deploy.join(file)), told, "t", &out, 5.0).unwrap();
            let run = RunConfig::load(&path).unwrap();
            assert_eq!(run.scenario_name, expected, "{file}");
            let bounded = matches!(run.scenario().unwrap().actuation, Actuation::Bounded(_));
            assert_eq!(bounded, expected.starts_with("robot"), "{file}");
        }
    }
}
