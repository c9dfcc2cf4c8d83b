//! `rollo-bench`: see the library's docs.

fn main() -> std::process::ExitCode {
    rollo_bench::main_entry()
}
