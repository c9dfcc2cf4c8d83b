//! rollo-px4, built inside the system-test package (the launcher runs it
//! when `ROLLO_PX4` names it).

fn main() -> std::process::ExitCode {
    rollo_runtime::service::service_main::<rollo_px4_driver::Px4Service>()
}
