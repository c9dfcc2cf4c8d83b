//! rollo-gateway, built inside the system-test package (the launcher runs
//! it when `ROLLO_GATEWAY` names it).

fn main() -> std::process::ExitCode {
    rollo_gateway::main_entry()
}
