//! The minimal reproduction of `docs/upstream/iceoryx2-allocation-per-loan.md`:
//! a publisher of a `u64` on its own iceoryx2 node, under an allocator that
//! counts, sends 10 000 samples after a warm-up and prints the allocations
//! per `send_copy`.
//!
//! ```sh
//! cargo run --release -p rollo-bench --example iceoryx2_alloc_per_loan
//! ```

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

use iceoryx2::prelude::*;

/// The system allocator, counting its allocations.
struct Counting;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

// SAFETY: forwards to the system allocator unchanged.
#[allow(unsafe_code)]
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: the caller's layout, as GlobalAlloc requires.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `alloc` with `layout`.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut config = iceoryx2::config::Config::default();
    let prefix = format!("allocperloan{}_", std::process::id());
    config.global.prefix =
        iceoryx2::prelude::FileName::new(prefix.as_bytes()).map_err(|e| format!("{e:?}"))?;
    let node = NodeBuilder::new()
        .config(&config)
        .create::<ipc::Service>()
        .map_err(|e| format!("{e:?}"))?;
    let service = node
        .service_builder(&"alloc-per-loan".try_into().map_err(|e| format!("{e:?}"))?)
        .publish_subscribe::<u64>()
        .open_or_create()
        .map_err(|e| format!("{e:?}"))?;
    let publisher = service
        .publisher_builder()
        .create()
        .map_err(|e| format!("{e:?}"))?;
    let subscriber = service
        .subscriber_builder()
        .create()
        .map_err(|e| format!("{e:?}"))?;
    for k in 0..100u64 {
        publisher.send_copy(k).map_err(|e| format!("{e:?}"))?;
        while subscriber
            .receive()
            .map_err(|e| format!("{e:?}"))?
            .is_some()
        {}
    }
    const N: u64 = 10_000;
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    for k in 0..N {
        publisher.send_copy(k).map_err(|e| format!("{e:?}"))?;
    }
    let sent = ALLOCATIONS.load(Ordering::Relaxed) - before;
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    let mut received = 0u64;
    while subscriber
        .receive()
        .map_err(|e| format!("{e:?}"))?
        .is_some()
    {
        received += 1;
    }
    let recv = ALLOCATIONS.load(Ordering::Relaxed) - before;
    println!(
        "{N} send_copy made {sent} allocations ({:.2} per send); receiving {received} made {recv}",
        sent as f64 / N as f64
    );
    drop((subscriber, publisher, service, node));
    // iceoryx2 keeps its node counter (`….global_mgmt`) after the last node
    // of a prefix has gone: nothing of this run stays behind.
    for e in std::fs::read_dir("/dev/shm")?.flatten() {
        let name = e.file_name().to_string_lossy().to_string();
        if name.starts_with(&prefix) && name.ends_with(".global_mgmt") {
            std::fs::remove_file(e.path())?;
        }
    }
    Ok(())
}
