//! The wake-up chain probe: the set's four hops (plant → estimator →
//! controller → allocator) with no computation, each stage a process at its
//! stage's core and priority, woken by an iceoryx2 event and passing the
//! sample on. It measures what the chain's wake-ups alone cost — per hop,
//! publish to woken, and end to end — for an event flavour: the default
//! (a Unix datagram socket) or a process-shared semaphore
//! ([`rollo_runtime::ipc::semaphore::SemaphoreService`]).

use anyhow::{Context, Result, anyhow, bail};
use iceoryx2::prelude::*;
use iceoryx2::service::Service;
use rollo_interfaces::{Header, ImuSample, service_name};
use rollo_runtime::clock::{FixedRate, now_ns};
use rollo_runtime::config::RunConfig;
use rollo_runtime::histogram::Latency;
use rollo_runtime::ipc::{SetNode, config_for, semaphore::SemaphoreService};
use rollo_runtime::lifecycle::{ready_and_wait_for_start, terminating};
use rollo_runtime::results::ServiceResult;

/// The stages, source first, each named after the set process whose core
/// and priority it takes.
pub const STAGES: [&str; 4] = ["plant", "estimator", "controller", "allocator"];

/// The event flavours compared.
pub const FLAVOURS: [&str; 2] = ["socket", "semaphore"];

/// The sequence number that tells the stages the run is over.
const STOP: u64 = u64::MAX;

fn topic(hop: usize) -> String {
    format!("wake-chain/hop{hop}")
}

/// Runs one stage of the chain with the flavour's events.
pub fn run_stage(stage: &str, flavour: &str, cfg: &RunConfig) -> Result<()> {
    match flavour {
        "socket" => run::<ipc::Service>(stage, flavour, cfg),
        "semaphore" => run::<SemaphoreService>(stage, flavour, cfg),
        other => bail!("no event flavour `{other}` (expected socket or semaphore)"),
    }
}

fn run<S: Service>(stage: &str, flavour: &str, cfg: &RunConfig) -> Result<()> {
    let started = now_ns();
    let index = STAGES
        .iter()
        .position(|s| *s == stage)
        .ok_or_else(|| anyhow!("no wake-chain stage `{stage}`"))?;
    let realtime = rollo_runtime::rt::apply(&cfg.deployment.plan(stage.parse()?));
    let name = format!("wake-{flavour}-{stage}");
    let data = SetNode::new(&cfg.prefix, &name)?;
    let events = NodeBuilder::new()
        .config(&config_for(&cfg.prefix)?)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<S>()
        .map_err(|e| anyhow!("creating the event node: {e:?}"))?;
    let event = |hop: usize| -> Result<_> {
        let full = service_name(&cfg.prefix, &format!("{}-{flavour}", topic(hop)));
        events
            .service_builder(&ServiceName::new(&full).map_err(|e| anyhow!("{e:?}"))?)
            .event()
            .open_or_create()
            .map_err(|e| anyhow!("opening event `{full}`: {e:?}"))
    };
    // Hop k goes from stage k to stage k + 1.
    let output = if index + 1 < STAGES.len() {
        Some((
            data.publisher::<ImuSample>(&topic(index))?,
            event(index)?
                .notifier_builder()
                .create()
                .map_err(|e| anyhow!("notifier: {e:?}"))?,
        ))
    } else {
        None
    };
    let input = if index > 0 {
        Some((
            data.subscriber::<ImuSample>(&topic(index - 1))?,
            event(index - 1)?
                .listener_builder()
                .create()
                .map_err(|e| anyhow!("listener: {e:?}"))?,
        ))
    } else {
        None
    };
    let mut r = ServiceResult::new(&name, realtime);
    let epoch = ready_and_wait_for_start(&name)?;
    let (mut wake, mut end_to_end, mut notify) = (Latency::new(), Latency::new(), Latency::new());
    let mut forward = |mut h: Header| -> Result<()> {
        if let Some((p, n)) = &output {
            h.publish_ns = now_ns();
            p.send_copy(ImuSample {
                header: h,
                ..ImuSample::default()
            })
            .map_err(|e| anyhow!("publishing: {e:?}"))?;
            n.notify().map_err(|e| anyhow!("notifying: {e:?}"))?;
            notify.record_ns(now_ns() - h.publish_ns);
        }
        Ok(())
    };
    let mut count = 0u64;
    match &input {
        None => {
            let mut clock = FixedRate::new(epoch, cfg.period_ns(), 0, 0);
            let end = epoch + (cfg.duration_s * 1e9) as u64;
            while let Some(tick) = clock.wait() {
                if tick.woke_ns >= end {
                    break;
                }
                count += 1;
                forward(Header::new(count, 0, now_ns()))?;
            }
            forward(Header::new(STOP, 0, now_ns()))?;
        }
        Some((sub, listener)) => 'run: loop {
            // An interrupted wait (termination's signal) is looked at below.
            if listener.blocking_wait(|_| {}).is_err() && terminating() {
                break 'run;
            }
            let woke = now_ns();
            while let Some(s) = sub.receive().context("receiving")? {
                let h = s.header;
                if h.seq == STOP {
                    // Passed on; the launcher stops the stage once the
                    // source has ended.
                    forward(h)?;
                    rollo_runtime::lifecycle::wait_for_termination();
                    break 'run;
                }
                wake.record_ns(woke.saturating_sub(h.publish_ns));
                count += 1;
                forward(h)?;
                if output.is_none() {
                    end_to_end.record_ns(now_ns().saturating_sub(h.origin_ns));
                }
            }
        },
    }
    r.set_counts(&crate::reference::StageCounts {
        samples: Some(count),
        ..Default::default()
    });
    r.histogram("wake", &wake);
    r.histogram("notify", &notify);
    r.histogram("end_to_end", &end_to_end);
    Ok(r.write(&cfg.out_dir, started)?)
}
