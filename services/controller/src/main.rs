//! `rollo-controller --run RUN.toml`: the controller process (also `rollo service controller`).

fn main() -> std::process::ExitCode {
    rollo_runtime::service::service_main::<rollo_controller::ControllerService>()
}
