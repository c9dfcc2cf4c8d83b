//! The rollo command line, built inside the system-test package.

fn main() -> std::process::ExitCode {
    rollo::main_entry()
}
