//! `rollo`: see the library's docs.

fn main() -> std::process::ExitCode {
    rollo::main_entry()
}
