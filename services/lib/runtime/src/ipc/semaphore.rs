//! An iceoryx2 service flavour whose events wake listeners through a
//! process-shared POSIX semaphore (iceoryx2-cal's `SemaphoreShmCountingBitSet`)
//! instead of the default Unix datagram socket; every other resource is the
//! default `ipc::Service`'s. A semaphore has no file descriptor: it cannot be
//! waited in `poll(2)` with other descriptors, and iceoryx2's timed wait on it
//! polls with back-off, so this flavour is only used for waits without a
//! deadline (see [`super::EventKind`]).

use core::fmt::Debug;

use iceoryx2::service::Service;
use iceoryx2_bb_elementary_traits::testing::abandonable::Abandonable;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
use iceoryx2_cal::shm_allocator::bump_allocator::BumpAllocator;
use iceoryx2_cal::shm_allocator::pool_allocator::PoolAllocator;
use iceoryx2_cal::{
    arc_sync_policy, bag, dynamic_storage, event, hash, monitoring, reactor,
    resizable_shared_memory, serialize, shared_memory, static_storage, zero_copy_connection,
};

/// `ipc::Service` with semaphore-woken events.
#[derive(Debug, Clone)]
pub struct SemaphoreService {}

impl Service for SemaphoreService {
    type StaticStorage = static_storage::recommended::Ipc;
    type ConfigSerializer = serialize::recommended::Recommended;
    type PersistentDynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> =
        dynamic_storage::recommended::PersistentIpc<T>;
    type Bag = bag::recommended::Recommended;
    type DynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> =
        dynamic_storage::recommended::Ipc<T>;
    type ServiceNameHasher = hash::recommended::Recommended;
    type SharedMemory = shared_memory::recommended::Ipc<PoolAllocator>;
    type ResizableSharedMemory = resizable_shared_memory::recommended::Ipc<PoolAllocator>;
    type Connection = zero_copy_connection::recommended::Ipc;
    type Event = event::SemaphoreShmCountingBitSet;
    type Monitoring = monitoring::recommended::Ipc;
    type Reactor = reactor::recommended::Ipc;
    type ArcThreadSafetyPolicy<T: Send + Debug + Abandonable> =
        arc_sync_policy::single_threaded::SingleThreaded<T>;
    type BlackboardMgmt<KeyType: Send + Sync + Debug + ZeroCopySend + 'static> =
        dynamic_storage::recommended::Ipc<KeyType>;
    type BlackboardPayload = shared_memory::recommended::Ipc<BumpAllocator>;
    type UniqueId = iceoryx2::unique_id_generator::unique_system_id::UniqueSystemId;
}

impl iceoryx2::service::internal::ServiceInternal<SemaphoreService> for SemaphoreService {}

/// The signal of the per-thread watchdog timers (interrupts a semaphore
/// wait; its handler does nothing else).
fn watchdog_signal() -> libc::c_int {
    libc::SIGRTMIN() + 1
}

extern "C" fn on_watchdog(_: libc::c_int) {}

/// The timer of the thread waiting on the process's semaphore listener, for
/// the termination handler to re-arm (0: none).
static WAITER_TIMER: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// A semaphore wait's deadline: a POSIX timer on CLOCK_MONOTONIC that sends
/// [`watchdog_signal`] to the waiting thread, so `sem_wait` returns EINTR
/// at the deadline — no periodic wake-up, no polling. Armed with an
/// absolute expiry and a 1 ms interval: if the expiry falls between the
/// waiter's last look at the clock and its `sem_wait`, the next interval
/// wakes it.
#[derive(Debug)]
pub struct WatchdogTimer {
    id: libc::timer_t,
    /// The armed expiry (ns), 0 when disarmed.
    armed: std::cell::Cell<u64>,
}

/// The interval after a missed expiry (ns).
const REARM_NS: u64 = 1_000_000;

fn timespec(ns: u64) -> libc::timespec {
    libc::timespec {
        tv_sec: (ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (ns % 1_000_000_000) as libc::c_long,
    }
}

impl WatchdogTimer {
    /// A timer signalling the calling thread. The first one of a process
    /// installs the signal's handler and is the one the termination handler
    /// re-arms.
    pub fn for_this_thread() -> Result<Self, super::IpcError> {
        // SAFETY: sigaction with a handler that does nothing (async-signal-safe),
        // without SA_RESTART so a semaphore wait returns EINTR; timer_create with
        // a fully initialised sigevent naming this thread.
        #[allow(unsafe_code)]
        unsafe {
            let mut sa: libc::sigaction = std::mem::zeroed();
            sa.sa_sigaction = on_watchdog as *const () as usize;
            libc::sigemptyset(&mut sa.sa_mask);
            sa.sa_flags = 0;
            if libc::sigaction(watchdog_signal(), &sa, std::ptr::null_mut()) != 0 {
                return Err(super::IpcError::Os {
                    action: "installing the watchdog signal's handler",
                    source: std::io::Error::last_os_error(),
                });
            }
            let mut ev: libc::sigevent = std::mem::zeroed();
            ev.sigev_notify = libc::SIGEV_THREAD_ID;
            ev.sigev_signo = watchdog_signal();
            ev.sigev_notify_thread_id = libc::gettid();
            let mut id: libc::timer_t = std::ptr::null_mut();
            if libc::timer_create(libc::CLOCK_MONOTONIC, &mut ev, &mut id) != 0 {
                return Err(super::IpcError::Os {
                    action: "creating the watchdog timer",
                    source: std::io::Error::last_os_error(),
                });
            }
            let _ = WAITER_TIMER.compare_exchange(
                0,
                id as usize,
                std::sync::atomic::Ordering::SeqCst,
                std::sync::atomic::Ordering::SeqCst,
            );
            Ok(Self {
                id,
                armed: std::cell::Cell::new(0),
            })
        }
    }

    /// Expires at `at_ns` (CLOCK_MONOTONIC; `u64::MAX`: disarmed).
    pub fn arm(&self, at_ns: u64) {
        let at = if at_ns == u64::MAX { 0 } else { at_ns.max(1) };
        if self.armed.get() == at {
            return;
        }
        let spec = libc::itimerspec {
            it_interval: timespec(if at == 0 { 0 } else { REARM_NS }),
            it_value: timespec(at),
        };
        // SAFETY: a timer this value owns, a valid itimerspec.
        #[allow(unsafe_code)]
        unsafe {
            libc::timer_settime(self.id, libc::TIMER_ABSTIME, &spec, std::ptr::null_mut());
        }
        self.armed.set(at);
    }
}

impl Drop for WatchdogTimer {
    fn drop(&mut self) {
        let _ = WAITER_TIMER.compare_exchange(
            self.id as usize,
            0,
            std::sync::atomic::Ordering::SeqCst,
            std::sync::atomic::Ordering::SeqCst,
        );
        // SAFETY: deleting the timer this value owns, once.
        #[allow(unsafe_code)]
        unsafe {
            libc::timer_delete(self.id);
        }
    }
}

/// Called by the termination handler: makes the waiting thread's timer
/// fire within a millisecond and every millisecond after, so a termination
/// that lands between the waiter's check and its `sem_wait` still ends the
/// wait (`timer_settime` is async-signal-safe).
pub fn wake_waiter_for_termination() {
    let id = WAITER_TIMER.load(std::sync::atomic::Ordering::SeqCst);
    if id == 0 {
        return;
    }
    let spec = libc::itimerspec {
        it_interval: timespec(REARM_NS),
        it_value: timespec(REARM_NS),
    };
    // SAFETY: a timer registered by a live WatchdogTimer (unregistered before deletion).
    #[allow(unsafe_code)]
    unsafe {
        libc::timer_settime(id as libc::timer_t, 0, &spec, std::ptr::null_mut());
    }
}
