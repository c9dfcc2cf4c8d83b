//! `rollo-gateway --run run.toml`: the set's Zenoh gateway (what `rollo up
//! --gateway` and `rollo gateway` start).

fn main() -> std::process::ExitCode {
    rollo_gateway::main_entry()
}
