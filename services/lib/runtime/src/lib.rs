//! What every rollo process shares: iceoryx2 node set-up under a prefix
//! ([`ipc`]), the fixed-rate loop on absolute deadlines ([`clock`]), core
//! pinning, SCHED_FIFO and mlockall ([`rt`]), latency histograms
//! ([`histogram`]), configuration with unknown keys rejected ([`config`],
//! [`scenario`]), start and stop ([`lifecycle`]), run records ([`record`]), each process's
//! results and typed counters ([`results`], [`counts`]), the one observer tap ([`observe`]), the one
//! client of the terrain-map server ([`terrain`]), each process's start-up
//! ([`service`]) and the errors of run files ([`error`]).

pub mod clock;
pub mod config;
pub mod counts;
pub mod error;
pub mod faults;
pub mod histogram;
pub mod ipc;
pub mod lifecycle;
pub mod observe;
pub mod pm_qos;
pub mod process;
pub mod record;
pub mod results;
pub mod rt;
pub mod scenario;
pub mod service;
pub mod terrain;
