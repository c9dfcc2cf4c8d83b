//! Real-time set-up of a process: core pinning (core_affinity), SCHED_FIFO
//! priority and mlockall, each applied when asked for and permitted, and
//! reported either way: a refusal is a fact for the report, not a failure.

use serde::{Deserialize, Serialize};

/// What a process asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RealtimePlan {
    /// Core to pin to, or none.
    pub core: Option<usize>,
    /// SCHED_FIFO priority 1–99, or 0 for the normal scheduler.
    pub priority: i32,
    /// Lock all current and future memory (mlockall).
    pub lock_memory: bool,
}

/// What was applied.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct RealtimeReport {
    /// The core the process is pinned to, if pinning succeeded.
    pub core: Option<usize>,
    /// SCHED_FIFO priority in force (0 = normal scheduler).
    pub priority: i32,
    /// True when memory is locked.
    pub memory_locked: bool,
    /// Every refusal, in words.
    pub refused: Vec<String>,
}

/// When locked memory is brought in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LockMode {
    /// Every mapping now and at its creation (the chain's processes: no page
    /// fault after start-up).
    Now,
    /// Each page when first touched (`MCL_ONFAULT`): for a process that maps
    /// a file larger than it will read, such as a tiled map, whose tiles are
    /// brought in around the robot.
    OnFault,
}

/// Applies `plan` to the calling thread (and, for mlockall, the process).
pub fn apply(plan: &RealtimePlan) -> RealtimeReport {
    apply_with(plan, LockMode::Now)
}

/// [`apply`], with the memory locked as `mode` says.
pub fn apply_with(plan: &RealtimePlan, mode: LockMode) -> RealtimeReport {
    let mut report = RealtimeReport::default();
    if let Some(core) = plan.core {
        let ids = core_affinity::get_core_ids().unwrap_or_default();
        match ids.into_iter().find(|c| c.id == core) {
            Some(id) if core_affinity::set_for_current(id) => report.core = Some(core),
            Some(_) => report
                .refused
                .push(format!("pinning to core {core} refused")),
            None => report
                .refused
                .push(format!("core {core} does not exist on this machine")),
        }
    }
    if plan.priority > 0 {
        let param = libc::sched_param {
            sched_priority: plan.priority.clamp(1, 99),
        };
        // rustix has no sched_setscheduler, and iceoryx2-bb-posix's maps
        // priorities through a 0–255 scale that cannot name every FIFO level.
        // SAFETY: sched_setscheduler on the calling thread (pid 0) with a valid param.
        #[allow(unsafe_code)]
        let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
        if rc == 0 {
            report.priority = param.sched_priority;
        } else {
            report.refused.push(format!(
                "SCHED_FIFO priority {} refused: {}",
                param.sched_priority,
                std::io::Error::last_os_error()
            ));
        }
    }
    if plan.lock_memory {
        use rustix::mm::MlockAllFlags;
        let mut flags = MlockAllFlags::CURRENT | MlockAllFlags::FUTURE;
        if mode == LockMode::OnFault {
            flags |= MlockAllFlags::ONFAULT;
        }
        match rustix::mm::mlockall(flags) {
            Ok(()) => report.memory_locked = true,
            Err(e) => report.refused.push(format!("mlockall refused: {e}")),
        }
    }
    report
}

/// Puts the calling thread under the normal scheduler (a helper thread
/// started by a SCHED_FIFO one inherits its priority, and must not compete
/// with the chain). `Err` says why it was refused.
pub fn normal_scheduler_for_this_thread() -> Result<(), String> {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: sched_setscheduler on the calling thread (pid 0) with a valid param.
    #[allow(unsafe_code)]
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_OTHER, &param) };
    if rc == 0 {
        Ok(())
    } else {
        Err(format!(
            "SCHED_OTHER refused: {}",
            std::io::Error::last_os_error()
        ))
    }
}

/// CPU time this process has used so far (user + system, µs).
pub fn process_cpu_time_us() -> u64 {
    let ts = rustix::time::clock_gettime(rustix::time::ClockId::ProcessCPUTime);
    ts.tv_sec as u64 * 1_000_000 + ts.tv_nsec as u64 / 1000
}

/// The peak resident set size of this process so far (bytes): `VmHWM` of
/// /proc/self/status (0 where it cannot be read).
pub fn peak_rss_bytes() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
            line.split_whitespace().nth(1)?.parse::<u64>().ok()
        })
        .map_or(0, |kib| kib * 1024)
}
