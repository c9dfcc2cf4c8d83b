//! One child process of the set (its pidfd, its output, its READY), and
//! the one poll the launcher blocks in.

use std::io::{ErrorKind, Read, Write};
use std::os::fd::OwnedFd;
use std::path::Path;
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};

use anyhow::{Context, Result, anyhow, bail};
use rollo_runtime::clock::now_ns;
use rollo_runtime::ipc::Listen;
use rollo_runtime::lifecycle::LAUNCHER_PID_ENV;
use rustix::event::{PollFd, PollFlags, poll};
use rustix::process::{Signal, pidfd_open, pidfd_send_signal};

/// How long a process may take to say READY.
pub(super) const READY_WITHIN_NS: u64 = 20_000_000_000;

/// One child process of the set.
pub(super) struct Running {
    pub(super) name: String,
    pub(super) child: Child,
    pub(super) stdin: Option<ChildStdin>,
    pub(super) stdout: Option<ChildStdout>,
    pub(super) pidfd: Option<OwnedFd>,
    log: std::fs::File,
    /// Bytes of stdout not yet ending in a newline.
    line: Vec<u8>,
    /// When it said READY (ns), and the PID it gave.
    pub(super) ready: Option<(u64, u32)>,
    /// When it was spawned (ns): READY is due within [`READY_WITHIN_NS`].
    pub(super) spawned_ns: u64,
}

impl Running {
    pub(super) fn spawn(
        exe: &Path,
        out: &Path,
        name: &str,
        args: &[String],
        append: bool,
    ) -> Result<Self> {
        let log = std::fs::OpenOptions::new()
            .create(true)
            .write(true)
            .append(append)
            .truncate(!append)
            .open(out.join(format!("{name}.log")))?;
        let mut command = Command::new(super::executable(exe, name));
        if append {
            command.env(rollo_runtime::lifecycle::RESTARTED_ENV, "1");
        }
        let mut child = command
            .args(args)
            .env(LAUNCHER_PID_ENV, std::process::id().to_string())
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::from(log.try_clone()?))
            .spawn()
            .with_context(|| format!("starting {name}"))?;
        let stdout = child.stdout.take().expect("piped");
        rustix::fs::fcntl_setfl(&stdout, rustix::fs::OFlags::NONBLOCK)
            .with_context(|| format!("{name}: non-blocking stdout"))?;
        let pid = rustix::process::Pid::from_child(&child);
        let pidfd = pidfd_open(pid, rustix::process::PidfdFlags::empty())
            .with_context(|| format!("{name}: pidfd_open"))?;
        Ok(Self {
            name: name.to_string(),
            stdin: child.stdin.take(),
            child,
            stdout: Some(stdout),
            pidfd: Some(pidfd),
            log,
            line: Vec::new(),
            ready: None,
            spawned_ns: now_ns(),
        })
    }

    /// Reads what the child wrote: the first line must be `READY name pid`,
    /// the rest goes to the log. Returns `Err` for a wrong first line.
    pub(super) fn read_output(&mut self) -> Result<()> {
        let Some(out) = self.stdout.as_mut() else {
            return Ok(());
        };
        let mut buf = [0u8; 4096];
        loop {
            match out.read(&mut buf) {
                Ok(0) => {
                    self.stdout = None;
                    break;
                }
                Ok(n) => self.line.extend_from_slice(&buf[..n]),
                Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                Err(e) if e.kind() == ErrorKind::Interrupted => continue,
                Err(e) => return Err(e).with_context(|| format!("reading {}'s output", self.name)),
            }
        }
        while let Some(i) = self.line.iter().position(|&b| b == b'\n') {
            let l: Vec<u8> = self.line.drain(..=i).collect();
            let l = String::from_utf8_lossy(&l[..i]).into_owned();
            if self.ready.is_none() {
                if !l.starts_with("READY") {
                    bail!("{}: unexpected first line `{l}`", self.name);
                }
                let pid = l
                    .split_whitespace()
                    .nth(2)
                    .and_then(|p| p.parse().ok())
                    .unwrap_or(0);
                self.ready = Some((now_ns(), pid));
            } else {
                let _ = writeln!(self.log, "{l}");
            }
        }
        Ok(())
    }

    pub(super) fn start(&mut self, epoch: u64) -> Result<()> {
        if let Some(stdin) = self.stdin.as_mut() {
            writeln!(stdin, "START {epoch}").with_context(|| format!("starting {}", self.name))?;
            stdin.flush()?;
        }
        Ok(())
    }

    pub(super) fn signal(&self, sig: Signal) {
        if let Some(fd) = &self.pidfd {
            let _ = pidfd_send_signal(fd, sig);
        }
    }

    /// Why it failed to start, from its log.
    pub(super) fn failed_to_start(&self, out: &Path, why: &str) -> anyhow::Error {
        let log = out.join(format!("{}.log", self.name));
        let text = std::fs::read_to_string(&log).unwrap_or_default();
        let lines: Vec<&str> = text.lines().filter(|l| l.contains("error")).collect();
        anyhow!(
            "{} failed to start: {why}{}{} (see {})",
            self.name,
            if lines.is_empty() { "" } else { ": " },
            lines.join("; "),
            log.display()
        )
    }
}

/// What the poll said, per source.
#[derive(Default)]
pub(super) struct Events {
    pub(super) ended: Vec<usize>,
    pub(super) output: Vec<usize>,
    pub(super) rotors: bool,
}

/// Blocks until a child ends or writes, the rotor event fires, or the
/// absolute time `until_ns` (CLOCK_MONOTONIC; `None`: no timeout).
pub(super) fn wait(
    running: &[Running],
    rotors: Option<&Listen>,
    until_ns: Option<u64>,
) -> Result<Events> {
    let mut fds: Vec<PollFd<'_>> = Vec::with_capacity(2 * running.len() + 1);
    let mut who: Vec<(usize, bool)> = Vec::with_capacity(fds.capacity());
    for (i, r) in running.iter().enumerate() {
        if let Some(p) = &r.pidfd {
            fds.push(PollFd::new(p, PollFlags::IN));
            who.push((i, true));
        }
        if let Some(o) = &r.stdout {
            fds.push(PollFd::new(o, PollFlags::IN));
            who.push((i, false));
        }
    }
    if let Some(l) = rotors {
        fds.push(PollFd::from_borrowed_fd(
            rollo_runtime::ipc::listener_fd(l),
            PollFlags::IN,
        ));
    }
    // Rotor commands already notified: look at the rest without blocking
    // (never a poll past a pending notification: ipc::take_pending).
    let pending = rotors.is_some_and(rollo_runtime::ipc::take_pending);
    let timeout = if pending {
        Some(rustix::time::Timespec {
            tv_sec: 0,
            tv_nsec: 0,
        })
    } else {
        until_ns.map(rollo_runtime::ipc::timeout_until)
    };
    match poll(&mut fds, timeout.as_ref()) {
        Ok(_) => {}
        Err(rustix::io::Errno::INTR) => {
            return Ok(Events {
                rotors: pending,
                ..Events::default()
            });
        }
        Err(e) => return Err(e).context("poll"),
    }
    let mut ev = Events {
        rotors: pending,
        ..Events::default()
    };
    for (k, fd) in fds.iter().enumerate() {
        if fd.revents().is_empty() {
            continue;
        }
        match who.get(k) {
            Some(&(i, true)) => ev.ended.push(i),
            Some(&(i, false)) => ev.output.push(i),
            None => ev.rotors = true,
        }
    }
    Ok(ev)
}
