//! `cargo bench`: the latency benchmark of the set (`rollo-bench bench`), as a
//! `harness = false` bench: the same runs, tables, `.hgrm` files and plots,
//! written under `target/rollo-bench/`.

use std::process::Command;

fn main() {
    // `cargo bench` passes `--bench`; a filter argument, if any, is ignored.
    let out = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/rollo-bench");
    let duration = std::env::var("ROLLO_BENCH_DURATION").unwrap_or_else(|_| "60".into());
    let status = Command::new(env!("CARGO_BIN_EXE_rollo-bench"))
        .args(["bench", "--duration", &duration, "--out"])
        .arg(&out)
        .status()
        .expect("running rollo-bench bench");
    assert!(status.success(), "rollo-bench bench failed");
}
