//! `rollo-px4 --run RUN.toml`: the PX4 driver (`rollo up` starts it in the
//! plant's place when the deployment has `[px4]`).

fn main() -> std::process::ExitCode {
    rollo_runtime::service::service_main::<rollo_px4_driver::Px4Service>()
}
