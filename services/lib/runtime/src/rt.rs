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

/// Applies `plan` to the calling thread (and, for mlockall, the process).
pub fn apply(plan: &RealtimePlan) -> RealtimeReport {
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
        // SAFETY: mlockall has no memory-safety preconditions.
        #[allow(unsafe_code)]
        let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
        if rc == 0 {
            report.memory_locked = true;
        } else {
            report.refused.push(format!(
                "mlockall refused: {}",
                std::io::Error::last_os_error()
            ));
        }
    }
    report
}

/// CPU time this process has used so far (user + system, µs).
pub fn process_cpu_time_us() -> u64 {
    let ru = rusage();
    let us = |t: libc::timeval| t.tv_sec as u64 * 1_000_000 + t.tv_usec as u64;
    us(ru.ru_utime) + us(ru.ru_stime)
}

/// The peak resident set size of this process so far (bytes).
pub fn peak_rss_bytes() -> u64 {
    rusage().ru_maxrss.max(0) as u64 * 1024
}

fn rusage() -> libc::rusage {
    let mut ru: libc::rusage = libc::rusage {
        ru_utime: libc::timeval {
            tv_sec: 0,
            tv_usec: 0,
        },
        ru_stime: libc::timeval {
            tv_sec: 0,
            tv_usec: 0,
        },
        ru_maxrss: 0,
        ru_ixrss: 0,
        ru_idrss: 0,
        ru_isrss: 0,
        ru_minflt: 0,
        ru_majflt: 0,
        ru_nswap: 0,
        ru_inblock: 0,
        ru_oublock: 0,
        ru_msgsnd: 0,
        ru_msgrcv: 0,
        ru_nsignals: 0,
        ru_nvcsw: 0,
        ru_nivcsw: 0,
    };
    // SAFETY: getrusage writes into the struct we own.
    #[allow(unsafe_code)]
    unsafe {
        libc::getrusage(libc::RUSAGE_SELF, &mut ru);
    }
    ru
}
