//! rollo-px4, built inside the system-test package (the launcher runs it
//! when `ROLLO_PX4` names it).

fn main() -> std::process::ExitCode {
    rollo_runtime::lifecycle::service_main("px4", rollo_px4_driver::run)
}
