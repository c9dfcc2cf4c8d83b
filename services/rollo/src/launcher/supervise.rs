//! Starting, watching and stopping the set's processes, on events only.
//!
//! One `poll(2)` carries everything the launcher waits for: a pidfd per
//! child (readable when it ends), each child's stdout (its `READY` line,
//! then its output for the log), and, when supervising, the rotor-command
//! event (to time a death's safe output and the resumption of control).
//! Its timeout is the next thing due — a `--kill`, a restart after its
//! delay, the end of the run — never a period: nothing is looked at again
//! unless something happened. A restart is spawned and the loop goes on;
//! its `READY` arrives as one more event, so a second death during a
//! restart is seen at once. Stopping sends SIGTERM through the pidfds and
//! waits on the same poll.

use std::collections::{BTreeMap, VecDeque};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use rollo_interfaces::{RotorCommand, TrueState, rotor_flags, topics};
use rollo_runtime::clock::now_ns;
use rollo_runtime::config::{RestartPolicy, SupervisorConfig};
use rollo_runtime::ipc::{Listen, SetNode, Sub};
use rollo_runtime::lifecycle::terminating;
use rollo_runtime::process::{Process, Role};
use rustix::process::Signal;

use super::child::{READY_WITHIN_NS, Running, wait};
use super::deaths::{FaultRecord, attribute};

/// What the launcher does while the set runs (real time): restart dead
/// processes by the deployment's policy, inject `kill -9`s, watch the rotor
/// commands to time the safe output and the resumption of control.
#[derive(Debug, Clone)]
pub struct Supervise {
    /// The set's prefix.
    pub prefix: String,
    /// The restart policy.
    pub policy: SupervisorConfig,
    /// Control period (ns).
    pub period_ns: u64,
    /// `kill -9` of process `name` at `t` seconds after the start.
    pub kills: Vec<(Process, f64)>,
    /// The run folder, where a restarted plant finds its state.
    pub out: PathBuf,
}

/// The launcher's own ports: the rotor commands and the true state.
struct Watch {
    _node: SetNode,
    listener: Listen,
    rotors: Sub<RotorCommand>,
    truth: Sub<TrueState>,
    last_truth: Option<TrueState>,
    /// Recent rotor commands (publish time, safe output), for a death
    /// detected after its first commands: the kernel's teardown can
    /// outlast a staleness bound.
    recent: VecDeque<(u64, bool)>,
}

impl Watch {
    fn open(prefix: &str) -> Result<Self> {
        let node = SetNode::new(prefix, "launcher")?;
        Ok(Self {
            listener: node.listener(topics::ROTORS)?,
            rotors: node.recording_subscriber::<RotorCommand>(topics::ROTORS)?,
            truth: node.recording_subscriber::<TrueState>(topics::TRUTH)?,
            _node: node,
            last_truth: None,
            recent: VecDeque::with_capacity(4096),
        })
    }

    fn drain(&mut self, faults: &mut [FaultRecord], period_ns: u64) -> Result<()> {
        let _ = self.listener.try_wait(|_| {});
        while let Some(t) = self.truth.receive().context("receiving true state")? {
            self.last_truth = Some(*t);
        }
        while let Some(c) = self.rotors.receive().context("receiving rotor command")? {
            let safe = c.flags & rotor_flags::SAFE_OUTPUT != 0;
            let at = c.header.publish_ns;
            attribute(faults, at, safe, period_ns);
            if self.recent.len() == self.recent.capacity() {
                self.recent.pop_front();
            }
            self.recent.push_back((at, safe));
        }
        Ok(())
    }
}

/// The set while it runs.
struct Set<'a> {
    exe: PathBuf,
    out: &'a Path,
    children: &'a [(String, Vec<String>)],
    running: Vec<Running>,
    faults: Vec<FaultRecord>,
    /// How long a process may take to stop after SIGTERM before SIGKILL (ns).
    stop_within_ns: u64,
}

impl Set<'_> {
    fn write_pids(&self) {
        let text: String = self
            .running
            .iter()
            .map(|r| format!("{} {}\n", r.name, r.child.id()))
            .collect();
        let tmp = self.out.join("pids.tmp");
        if std::fs::write(&tmp, text).is_ok() {
            let _ = std::fs::rename(tmp, self.out.join("pids"));
        }
    }

    fn args(&self, name: &str) -> &[String] {
        &self
            .children
            .iter()
            .find(|c| c.0 == name)
            .expect("a child of the set")
            .1
    }

    /// Reads the children's output; `Err` for a child that announced itself wrongly.
    fn read(&mut self, which: &[usize]) -> Result<()> {
        for &i in which {
            let r = &mut self.running[i];
            if let Err(e) = r.read_output() {
                return Err(r.failed_to_start(self.out, &format!("{e:#}")));
            }
        }
        Ok(())
    }

    /// Waits until every child said READY; a child that ends or announces
    /// itself wrongly first fails the start, with its log's errors quoted.
    fn wait_ready(&mut self) -> Result<()> {
        let deadline = now_ns() + READY_WITHIN_NS;
        while self.running.iter().any(|r| r.ready.is_none()) {
            if terminating() {
                bail!("interrupted while the set was starting");
            }
            if now_ns() >= deadline {
                bail!("processes not ready within 20 s");
            }
            let ev = wait(&self.running, None, Some(deadline))?;
            self.read(&ev.output)?;
            for i in ev.ended {
                let r = &mut self.running[i];
                let _ = r.read_output();
                if r.ready.is_none() {
                    let status = r.child.wait()?;
                    return Err(
                        r.failed_to_start(self.out, &format!("exited before READY ({status})"))
                    );
                }
            }
        }
        Ok(())
    }

    /// Stops the drivers of real hardware first (their outputs go to the
    /// hardware's safe state while the chain still runs), then the set,
    /// then its observers (by [`role`]), so that what the set publishes
    /// while it stops — the allocator's last safe output — is still
    /// recorded.
    fn stop_all(&mut self) -> Result<()> {
        let is_driver = |name: &str| role(name) == Role::Driver;
        let began = self.signal_stop(is_driver);
        // When the stop began (CLOCK_MONOTONIC ns: the drivers' SIGTERM),
        // as `started` has the epoch, for whoever times the set's stop from
        // outside; written once the signals are out, not before them.
        let _ = std::fs::write(self.out.join("stopping"), format!("{began}\n"));
        let drivers = self.await_stop(is_driver);
        let set = self.stop(|name| role(name) <= Role::Chain);
        let observers = self.stop(|_| true);
        drivers.and(set).and(observers)
    }

    /// Sends SIGTERM to the children `which` picks and waits for them on
    /// their pidfds (and their output); those not ended within the stop
    /// timeout are killed.
    fn stop(&mut self, which: impl Fn(&str) -> bool) -> Result<()> {
        self.signal_stop(&which);
        self.await_stop(which)
    }

    /// Sends SIGTERM to the children `which` picks; returns when (ns).
    fn signal_stop(&mut self, which: impl Fn(&str) -> bool) -> u64 {
        let at = now_ns();
        for r in self.running.iter_mut().filter(|r| which(&r.name)) {
            r.stdin.take();
            r.signal(Signal::TERM);
        }
        at
    }

    /// Waits for the children `which` picks, signalled by
    /// [`Self::signal_stop`], to end; those not ended within the stop
    /// timeout are killed.
    fn await_stop(&mut self, which: impl Fn(&str) -> bool) -> Result<()> {
        let deadline = now_ns() + self.stop_within_ns;
        let mut failures = Vec::new();
        let stopping = |r: &Running| r.pidfd.is_some() && which(&r.name);
        while self.running.iter().any(stopping) {
            let ev = wait(&self.running, None, Some(deadline))?;
            let _ = self.read(&ev.output);
            for i in ev.ended {
                let r = &mut self.running[i];
                let _ = r.read_output();
                r.pidfd = None;
                let status = r.child.wait()?;
                if !status.success() {
                    failures.push(format!("{} exited with {status}", r.name));
                }
            }
            if now_ns() >= deadline {
                for r in self.running.iter_mut().filter(|r| stopping(r)) {
                    r.signal(Signal::KILL);
                    let _ = r.child.wait();
                    r.pidfd = None;
                    failures.push(format!(
                        "{} did not stop within {} ms and was killed (supervisor.stop_timeout_ms)",
                        r.name,
                        self.stop_within_ns / 1_000_000
                    ));
                }
            }
        }
        if failures.is_empty() {
            Ok(())
        } else {
            bail!("{}", failures.join("; "))
        }
    }
}

/// The role of child `name` in the stop order: a process of the set's, or
/// the chain's for a child that is none (the bench's own stages).
fn role(name: &str) -> Role {
    name.parse::<Process>().map_or(Role::Chain, Process::role)
}

/// Starts `children` (name, arguments of this executable) with their logs in
/// `out`, waits for all to be READY, gives them a common epoch, and lets them
/// run for `duration_s` — or, with `done_when`, until that child exits
/// successfully — then stops them all. With `supervise`, a process that dies
/// is detected at once, its iceoryx2 resources are cleaned and it is
/// restarted by the policy. Returns (run result with the deaths seen, stop
/// result).
pub fn launch(
    out: &Path,
    children: &[(String, Vec<String>)],
    duration_s: f64,
    done_when: Option<&str>,
    supervise: Option<&Supervise>,
) -> (Result<Vec<FaultRecord>>, Result<()>) {
    let exe = match std::env::current_exe().context("locating the rollo executable") {
        Ok(e) => e,
        Err(e) => return (Err(e), Ok(())),
    };
    let mut set = Set {
        exe,
        out,
        children,
        running: Vec::new(),
        faults: Vec::new(),
        stop_within_ns: supervise
            .map_or(SupervisorConfig::default().stop_timeout_ms, |s| {
                s.policy.stop_timeout_ms
            })
            .saturating_mul(1_000_000),
    };
    let result = run(&mut set, duration_s, done_when, supervise);
    let stopped = set.stop_all();
    (result.map(|()| set.faults), stopped)
}

fn run(
    set: &mut Set<'_>,
    duration_s: f64,
    done_when: Option<&str>,
    supervise: Option<&Supervise>,
) -> Result<()> {
    // First, the launcher's own node, subscribed before anything is published.
    let mut watch = supervise.map(|s| Watch::open(&s.prefix)).transpose()?;
    for (name, args) in set.children {
        set.running
            .push(Running::spawn(&set.exe, set.out, name, args, false)?);
    }
    set.write_pids();
    set.wait_ready()?;
    let epoch = now_ns() + 50_000_000;
    for r in &mut set.running {
        r.start(epoch)?;
    }
    // Every process has its START: the run's epoch (CLOCK_MONOTONIC ns),
    // for whoever waits on the set from outside.
    let _ = std::fs::write(set.out.join("started"), format!("{epoch}\n"));
    let end_ns = epoch + (duration_s * 1e9) as u64 + 200_000_000;
    let mut kills: Vec<(String, u64)> = supervise
        .map(|s| {
            s.kills
                .iter()
                .map(|(n, t)| (n.to_string(), epoch + (t * 1e9) as u64))
                .collect()
        })
        .unwrap_or_default();
    let mut pending_kills: Vec<(String, u64)> = Vec::new();
    let mut restarts: Vec<(String, u64)> = Vec::new();
    let mut restarted: BTreeMap<String, u32> = BTreeMap::new();
    let period_ns = supervise.map_or(1_000_000, |s| s.period_ns);
    loop {
        let starting = set
            .running
            .iter()
            .filter(|r| r.ready.is_none())
            .map(|r| r.spawned_ns + READY_WITHIN_NS);
        let next = kills
            .iter()
            .map(|k| k.1)
            .chain(restarts.iter().map(|r| r.1))
            .chain(starting)
            .chain(done_when.is_none().then_some(end_ns))
            .min();
        let ev = wait(&set.running, watch.as_ref().map(|w| &w.listener), next)?;
        if terminating() {
            return Ok(());
        }
        let now = now_ns();
        if let Some(w) = watch.as_mut() {
            w.drain(&mut set.faults, period_ns)?;
        }
        // Output: a restarted process's READY, then its START.
        set.read(&ev.output)?;
        for r in set.running.iter_mut().filter(|r| r.stdin.is_some()) {
            let Some((ready_ns, pid)) = r.ready else {
                continue;
            };
            if let Some(f) = set
                .faults
                .iter_mut()
                .rev()
                .find(|f| f.process == r.name && f.restarted && f.ready_ns.is_none())
            {
                f.new_pid = Some(pid);
                f.ready_ns = Some(ready_ns);
                f.restart_us = Some((ready_ns - f.detected_ns) as f64 / 1e3);
                r.start(epoch)?;
            }
        }
        if let Some(r) = set
            .running
            .iter()
            .find(|r| r.ready.is_none() && now >= r.spawned_ns + READY_WITHIN_NS)
        {
            bail!("restarting {}: not ready within 20 s", r.name);
        }
        // Deaths.
        for i in ev.ended {
            let r = &mut set.running[i];
            let _ = r.read_output();
            r.pidfd = None;
            let status = r.child.wait()?;
            if done_when == Some(r.name.as_str()) && status.success() {
                return Ok(());
            }
            let Some(s) = supervise else {
                bail!(
                    "{} exited early ({status}); see {}/{}.log",
                    r.name,
                    set.out.display(),
                    r.name
                );
            };
            if r.ready.is_none() {
                return Err(r.failed_to_start(set.out, &format!("exited before READY ({status})")));
            }
            let killed_ns = pending_kills
                .iter()
                .position(|k| k.0 == r.name)
                .map(|k| pending_kills.remove(k).1);
            let mut f = FaultRecord {
                process: r.name.clone(),
                pid: r.child.id(),
                status: status.to_string(),
                killed_ns,
                detected_ns: now,
                ..FaultRecord::default()
            };
            if let Some(k) = killed_ns {
                f.detection_us = Some(now.saturating_sub(k) as f64 / 1e3);
                f.detection_cycles = Some(now.saturating_sub(k).div_ceil(s.period_ns));
            }
            f.dead_nodes_cleaned = rollo_runtime::ipc::cleanup_dead_nodes(&s.prefix)?;
            let n = restarted.entry(r.name.clone()).or_default();
            let allowed =
                s.policy.restart == RestartPolicy::OnFailure && *n < s.policy.max_restarts;
            let name = r.name.clone();
            set.faults.push(f);
            if let Some(w) = &watch {
                let k = set.faults.len() - 1;
                for &(at, safe) in &w.recent {
                    attribute(&mut set.faults[k..], at, safe, period_ns);
                }
            }
            if !allowed {
                bail!(
                    "{name} died ({status}) and the restart policy ({:?}, {} restarts of at most {}) does not restart it; the set was stopped (see {}/{name}.log)",
                    s.policy.restart,
                    n,
                    s.policy.max_restarts,
                    set.out.display()
                );
            }
            *n += 1;
            restarts.push((name, now + s.policy.restart_delay_ms * 1_000_000));
        }
        // Restarts due: spawned now, READY comes as an event.
        let now = now_ns();
        let (due, later): (Vec<_>, Vec<_>) = restarts.into_iter().partition(|r| r.1 <= now);
        restarts = later;
        for (name, _) in due {
            let s = supervise.expect("restarts only when supervising");
            if name == Process::Plant.name()
                && let Some(t) = watch.as_ref().and_then(|w| w.last_truth.as_ref())
            {
                std::fs::write(
                    rollo_plant::Resume::path(&s.out),
                    serde_json::to_string(&rollo_plant::Resume::of(t))?,
                )?;
            }
            let i = set
                .running
                .iter()
                .position(|r| r.name == name)
                .expect("running");
            let args = set.args(&name).to_vec();
            set.running[i] = Running::spawn(&set.exe, set.out, &name, &args, true)?;
            if let Some(f) = set.faults.iter_mut().rev().find(|f| f.process == name) {
                f.restarted = true;
            }
            set.write_pids();
        }
        // Kills due.
        let now = now_ns();
        let (due, later): (Vec<_>, Vec<_>) = kills.into_iter().partition(|k| k.1 <= now);
        kills = later;
        for (name, _) in due {
            let Some(r) = set.running.iter().find(|r| r.name == name) else {
                bail!("--kill {name}: no such process in the set");
            };
            let t = now_ns();
            r.signal(Signal::KILL);
            pending_kills.push((name, t));
        }
        if done_when.is_none() && now_ns() >= end_ns {
            return Ok(());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn children_stop_by_their_role_and_the_benchs_own_with_the_chain() {
        assert_eq!(role("px4"), Role::Driver);
        for p in Process::CHAIN {
            assert_eq!(role(p.name()), Role::Chain, "{p}");
        }
        for p in Process::OBSERVERS {
            assert_eq!(role(p.name()), Role::Observer, "{p}");
        }
        assert_eq!(role("uds-plant"), Role::Chain);
    }
}
