//! `rollo-estimator --run RUN.toml`: the estimator process (also `rollo service estimator`).

fn main() -> std::process::ExitCode {
    rollo_runtime::service::service_main::<rollo_estimator::EstimatorService>()
}
