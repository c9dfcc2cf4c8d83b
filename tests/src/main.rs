//! The rollo command line and the bench's commands (`rollo-bench`: the
//! permission test's intruder, `bench`), built inside the system-test package.

fn main() -> std::process::ExitCode {
    rollo_bench::main_entry()
}
