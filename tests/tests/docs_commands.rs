//! Every command the README and `docs/` mark runnable runs. A runnable
//! block is a fenced block opened with ```` ```sh runnable ````; its lines
//! run in order, in one fresh folder, as `bash -e` would run them, with
//! `cargo run --release --` replaced by the rollo under test, each `up` and
//! `sim` cut to a 1 s run (`--duration 1`, put in or replacing the
//! block's), and each `up` on a prefix of its own. A block that is not
//! marked is not run (a command that waits for another program, or runs
//! for an hour, stays unmarked).

mod common;

use std::path::Path;
use std::process::Command;

/// The runnable blocks of `text`: each a list of commands (continuation
/// lines joined, comments after `  #` dropped).
fn runnable_blocks(text: &str) -> Vec<Vec<String>> {
    let mut blocks = Vec::new();
    let mut current: Option<Vec<String>> = None;
    let mut pending = String::new();
    for line in text.lines() {
        let fence = line.trim_start();
        if fence.starts_with("```") {
            match current.take() {
                Some(b) => blocks.push(b),
                None if fence == "```sh runnable" => current = Some(Vec::new()),
                None => {}
            }
            continue;
        }
        let Some(block) = current.as_mut() else {
            continue;
        };
        let code = line.split("  #").next().unwrap_or("").trim_end();
        if let Some(head) = code.strip_suffix('\\') {
            pending.push_str(head);
            continue;
        }
        pending.push_str(code);
        let command = std::mem::take(&mut pending).trim().to_string();
        if !command.is_empty() {
            block.push(command);
        }
    }
    blocks
}

/// `command` as the test runs it: the binary under test, a 1 s run, a
/// prefix of its own.
fn shortened(command: &str, n: usize) -> String {
    let c = command.replace("cargo run --release --", common::ROLLO);
    let mut words: Vec<String> = c.split(' ').map(str::to_string).collect();
    let sub = words.get(1).cloned().unwrap_or_default();
    if (sub == "up" || sub == "sim") && words[0] == common::ROLLO {
        match words.iter().position(|w| w == "--duration") {
            Some(i) if i + 1 < words.len() => words[i + 1] = "1".into(),
            _ => words.extend(["--duration".into(), "1".into()]),
        }
        if sub == "up" && !words.iter().any(|w| w == "--prefix") {
            words.extend(["--prefix".into(), format!("docs{}n{n}", std::process::id())]);
        }
    }
    words.join(" ")
}

#[test]
fn the_blocks_are_found_and_shortened() {
    let text = "x\n```sh\ncargo run --release -- up\n```\n```sh runnable\n\
                cargo run --release -- up --scenario a \\\n    --duration 60   # a minute\n\
                cargo run --release -- terrain fit a.ply --out a.rmap\n```\n";
    let blocks = runnable_blocks(text);
    assert_eq!(blocks.len(), 1);
    assert_eq!(
        blocks[0],
        [
            "cargo run --release -- up --scenario a     --duration 60",
            "cargo run --release -- terrain fit a.ply --out a.rmap"
        ]
    );
    let up = shortened(&blocks[0][0], 3);
    assert!(up.contains("--duration 1 --prefix docs"), "{up}");
    // (The prefix holds the test's PID, which may hold "60" too.)
    assert!(!up.contains("--duration 60"), "{up}");
    assert_eq!(
        shortened(&blocks[0][1], 3),
        format!("{} terrain fit a.ply --out a.rmap", common::ROLLO)
    );
}

#[test]
fn every_runnable_command_in_the_docs_runs() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut files = vec![root.join("README.md")];
    let mut docs: Vec<_> = std::fs::read_dir(root.join("docs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "md"))
        .collect();
    docs.sort();
    files.extend(docs);
    let mut ran = 0;
    for file in &files {
        let text = std::fs::read_to_string(file).unwrap();
        for (b, block) in runnable_blocks(&text).iter().enumerate() {
            let dir = tempfile::tempdir().unwrap();
            for (i, command) in block.iter().enumerate() {
                let c = shortened(command, ran + i);
                let o = Command::new("bash")
                    .args(["-e", "-c", &c])
                    .current_dir(dir.path())
                    .output()
                    .unwrap();
                assert!(
                    o.status.success(),
                    "{} block {b}: `{command}` failed ({}):\n{}\n{}",
                    file.display(),
                    o.status,
                    String::from_utf8_lossy(&o.stdout),
                    String::from_utf8_lossy(&o.stderr)
                );
            }
            ran += block.len();
        }
    }
    assert!(ran >= 10, "only {ran} runnable commands in the docs");
    eprintln!("{ran} runnable commands of the docs ran");
}
