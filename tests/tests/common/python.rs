//! A Python with the packages a test needs, provisioned from PyPI on first
//! use into a virtual environment under the build's `target/tmp`, so the
//! README's test command passes on a machine with only Python 3 (no pip
//! packages installed). Test binaries run in parallel: a file lock makes
//! one of them build the environment while the others wait for it.

use std::path::{Path, PathBuf};
use std::process::Command;

/// An interpreter that imports the packages asked for.
#[derive(Debug, Clone)]
pub struct Python {
    /// The interpreter.
    pub exe: PathBuf,
    /// Extra `PYTHONPATH` (when packages went to a folder, not a venv).
    pub path: Option<PathBuf>,
}

impl Python {
    /// `PYTHONPATH=… ` to put before the interpreter in a shell line
    /// (empty when the packages are in a venv).
    pub fn shell_env(&self) -> String {
        self.path
            .as_ref()
            .map(|p| format!("PYTHONPATH={} ", p.display()))
            .unwrap_or_default()
    }

    /// A command running this interpreter.
    pub fn command(&self) -> Command {
        let mut c = Command::new(&self.exe);
        if let Some(p) = &self.path {
            c.env("PYTHONPATH", p);
        }
        c
    }
}

/// Python with `packages` (pip requirement, module to import), or `None`
/// when this machine has no `python3` at all — the only case in which a
/// test may skip, and it says so loudly. Any other failure (no network to
/// PyPI, a package that will not install) panics with pip's own words.
pub fn with_packages(packages: &[(&str, &str)]) -> Option<Python> {
    let Ok(v) = Command::new("python3").arg("--version").output() else {
        eprintln!(
            "\n*** SKIPPED: no `python3` on this machine; this test needs Python 3 \
             (its packages {:?} are installed from PyPI on first use) ***\n",
            packages.iter().map(|p| p.0).collect::<Vec<_>>()
        );
        return None;
    };
    assert!(v.status.success(), "python3 --version failed");
    let key: String = packages
        .iter()
        .map(|p| p.0.replace(|c: char| !c.is_ascii_alphanumeric(), "_"))
        .collect::<Vec<_>>()
        .join("-");
    let root = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("python-{key}"));
    std::fs::create_dir_all(root.parent().unwrap()).unwrap();
    let lock = std::fs::File::create(root.with_extension("lock")).unwrap();
    lock.lock().expect("locking the Python environment");
    let venv = root.join("venv");
    let venv_python = Python {
        exe: venv.join("bin/python"),
        path: None,
    };
    let folder_python = Python {
        exe: PathBuf::from("python3"),
        path: Some(root.join("site")),
    };
    for p in [&venv_python, &folder_python] {
        if imports(p, packages) {
            return Some(p.clone());
        }
    }
    let reqs: Vec<&str> = packages.iter().map(|p| p.0).collect();
    // A virtual environment where `venv` has pip; else a package folder.
    let made = Command::new("python3")
        .args(["-m", "venv", "--clear"])
        .arg(&venv)
        .output()
        .is_ok_and(|o| o.status.success());
    let (python, mut install) = if made {
        let mut c = venv_python.command();
        c.args(["-m", "pip", "install"]);
        (venv_python, c)
    } else {
        let mut c = Command::new("python3");
        c.args(["-m", "pip", "install", "--target"])
            .arg(root.join("site"));
        (folder_python, c)
    };
    eprintln!(
        "provisioning Python packages {reqs:?} from PyPI into {}",
        root.display()
    );
    let o = install
        .args(["--disable-pip-version-check", "--quiet"])
        .args(&reqs)
        .output()
        .expect("running pip");
    assert!(
        o.status.success(),
        "installing {reqs:?} from PyPI failed (this test needs them):\n{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        imports(&python, packages),
        "{reqs:?} installed but do not import"
    );
    Some(python)
}

fn imports(p: &Python, packages: &[(&str, &str)]) -> bool {
    if p.path.as_ref().is_some_and(|d| !d.exists()) || (p.path.is_none() && !p.exe.exists()) {
        return false;
    }
    let script: String = packages
        .iter()
        .map(|p| format!("import {}\n", p.1))
        .collect();
    p.command()
        .args(["-c", &script])
        .output()
        .is_ok_and(|o| o.status.success())
}
