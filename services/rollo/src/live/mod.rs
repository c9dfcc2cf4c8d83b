//! `rollo foxglove`: the set live in Foxglove, off the critical chain.
//!
//! A process of its own (`rollo up --foxglove [ADDR]`), under the normal
//! scheduler at nice 10 on the plant's core like the recorder. It takes
//! what the services hold every 10 ms (subscribers with 256-sample
//! buffers: the chain never waits on it) and serves, on a Foxglove
//! WebSocket server (the Foxglove SDK, `foxglove` crate, no TLS, no
//! compression):
//!
//! - every service of the set as a channel `/{topic}` with its OMG IDL
//!   schema and CDR messages — the bytes of the recordings — at most
//!   `raw_rate_hz` per channel (the newest sample each time; the rest are
//!   counted as `decimated`);
//! - `/scene`: a `foxglove.SceneUpdate` at `scene_rate_hz` — the terrain as
//!   a mesh (the terrain the set serves, analytic or fitted map) and the
//!   reference path once a second, the sphere with its body axes, the
//!   contact point, the actual path, the contact force and the rotor thrusts
//!   as arrows every time ([`rollo_scene`]);
//! - `/errors` and `/latency` (JSON): the tracking error against the
//!   reference and each process's latency percentiles, for Plot panels.
//!
//! Nothing flows the other way: the server advertises no client-publish,
//! parameter or service capability, and its subscribers only read. A slow
//! client's queue drops its oldest messages (the SDK's backlog); samples the
//! live view could not take in time are counted as `missed` (sequence gaps).

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use anyhow::{Context, Result, anyhow};
use foxglove::messages::SceneUpdate;
use foxglove::{
    Channel, ChannelBuilder, Context as FoxContext, RawChannel, Schema, WebSocketServer,
};
use nalgebra::{Vector2, Vector3};
use rollo_interfaces::schema::from_cdr;
use rollo_interfaces::topic_types::{self, OBSERVED};
use rollo_interfaces::{
    ControlReference, Diagnostics, RotorCommand, StateEstimate, TrueState, topics,
};
use rollo_runtime::clock::{FixedRate, now_ns};
use rollo_runtime::config::RunConfig;
use rollo_runtime::counts::FoxgloveCounts;
use rollo_runtime::ipc::SetNode;
use rollo_runtime::lifecycle::{ready_and_wait_for_start, terminating};
use rollo_runtime::observe::{Rate, Tap};
use rollo_runtime::process::Process;
use rollo_runtime::results::ServiceResult;
use rollo_scene::{Scene, Trail};

mod scene;

pub use scene::{StaticScene, moving_scene, scene_update, static_scene};

/// Foxglove's own default address.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";

/// What the live view is to do.
#[derive(Debug, Clone)]
pub struct LiveOptions {
    /// Address to listen on, `host:port` (port 0: any free port).
    pub listen: String,
    /// Most messages per second per service channel.
    pub raw_rate_hz: f64,
    /// Scene updates per second.
    pub scene_rate_hz: f64,
    /// Per-client queue of the WebSocket server (messages); the oldest go
    /// when a slow client lets it fill.
    pub backlog: usize,
}

impl Default for LiveOptions {
    fn default() -> Self {
        Self {
            listen: DEFAULT_ADDR.into(),
            raw_rate_hz: 100.0,
            scene_rate_hz: 20.0,
            backlog: 1024,
        }
    }
}

/// Channel `/{topic}` of a topic of the table: its OMG IDL schema, CDR
/// messages.
fn raw_channel(ctx: &Arc<FoxContext>, topic: &'static str) -> Result<Arc<RawChannel>> {
    let (name, text) = topic_types::schema(topic).expect("a topic of the table");
    ChannelBuilder::new(format!("/{topic}"))
        .context(ctx)
        .message_encoding("cdr")
        .schema(Schema::new(name, "omgidl", text.into_bytes()))
        .add_metadata(
            "iceoryx2_type",
            topic_types::type_name(topic).expect("a topic of the table"),
        )
        .build_raw()
        .map_err(|e| anyhow!("channel /{topic}: {e}"))
}

/// The newest samples the scene and the plots are drawn from.
#[derive(Default)]
struct Latest {
    truth: Option<TrueState>,
    estimate: Option<StateEstimate>,
    reference: Option<ControlReference>,
    rotors: Option<RotorCommand>,
}

/// Counts the clients (the server's listener).
#[derive(Default)]
struct Clients {
    connected: AtomicU64,
    subscriptions: AtomicU64,
}

impl foxglove::websocket::ServerListener for Clients {
    fn on_client_connect(&self) {
        self.connected.fetch_add(1, Ordering::Relaxed);
    }
    fn on_subscribe(
        &self,
        _client: foxglove::websocket::Client,
        _channel: foxglove::websocket::ChannelView,
    ) {
        self.subscriptions.fetch_add(1, Ordering::Relaxed);
    }
}

fn json_channel(
    ctx: &Arc<FoxContext>,
    topic: &str,
    name: &str,
    schema: serde_json::Value,
) -> Result<Arc<RawChannel>> {
    ChannelBuilder::new(topic)
        .context(ctx)
        .message_encoding("json")
        .schema(Schema::new(
            name,
            "jsonschema",
            schema.to_string().into_bytes(),
        ))
        .build_raw()
        .map_err(|e| anyhow!("channel {topic}: {e}"))
}

/// Serves the set of `run` live until terminated.
pub fn serve(run: &RunConfig, o: &LiveOptions) -> Result<()> {
    let started = now_ns();
    let realtime = rollo_runtime::rt::apply(&run.deployment.plan(Process::Foxglove));
    // Below everything else on its core, as the recorder.
    let _ = rustix::process::setpriority_process(None, 10);
    let scenario = run.scenario()?;
    let terrain = rollo_terrain_map::served(run, &scenario.terrain)?;
    let fixed = static_scene(run)?;
    let (host, port) = o
        .listen
        .rsplit_once(':')
        .and_then(|(h, p)| {
            Some((
                h.trim_matches(['[', ']']).to_string(),
                p.parse::<u16>().ok()?,
            ))
        })
        .ok_or_else(|| anyhow!("--foxglove `{}`: expected HOST:PORT", o.listen))?;
    let ctx = FoxContext::new();
    let clients = Arc::new(Clients::default());
    let server = WebSocketServer::new()
        .name(format!("rollo {}", run.prefix))
        .bind(host.clone(), port)
        .context(&ctx)
        .message_backlog_size(o.backlog)
        .listener(clients.clone())
        .start_blocking()
        .map_err(|e| anyhow!("the Foxglove server on {}: {e}", o.listen))?;
    let addr = format!("{host}:{}", server.port());
    std::fs::write(run.out_dir.join("foxglove.addr"), &addr).context("writing foxglove.addr")?;
    eprintln!("rollo foxglove: serving the set on ws://{addr}");
    let node = SetNode::new(&run.prefix, Process::Foxglove.name())?;
    let mut tap = Tap::new();
    let mut channels = Vec::new();
    for topic in OBSERVED {
        channels.push(raw_channel(&ctx, topic)?);
        tap.subscribe(&node, topic, Rate::AtMost(o.raw_rate_hz))?;
    }
    // Samples handed on that reached a client (sent to a channel with sinks).
    let mut forwarded = vec![0u64; channels.len()];
    let mut latest = Latest::default();
    let scene: Channel<SceneUpdate> = ChannelBuilder::new("/scene").context(&ctx).build();
    let errors = json_channel(
        &ctx,
        "/errors",
        "rollo.TrackingError",
        serde_json::json!({
            "type": "object",
            "properties": {
                "t": {"type": "number", "description": "sample time (s)"},
                "e": {"type": "array", "items": {"type": "number"}, "description": "reference − actual: contact point x, y (m) and ψ (rad), or ω (rad/s, inertial)"},
                "norm": {"type": "number", "description": "|e| of the tracked axes"}
            }
        }),
    )?;
    let latency = json_channel(
        &ctx,
        "/latency",
        "rollo.Latency",
        serde_json::json!({
            "type": "object",
            "properties": {
                "process": {"type": "string"},
                "p50_us": {"type": "number"}, "p99_us": {"type": "number"},
                "p999_us": {"type": "number"}, "p9999_us": {"type": "number"},
                "max_us": {"type": "number"}
            }
        }),
    )?;
    let epoch = ready_and_wait_for_start(Process::Foxglove.name())?;
    let tick_ns = 10_000_000;
    let scene_every = ((1.0 / o.scene_rate_hz.max(0.1)) / 1e-2).round().max(1.0) as u64;
    let mut clock = FixedRate::new(epoch.max(now_ns()), tick_ns, 0, 0);
    let mut trail = Trail::new(2000, 0.01);
    let (mut scene_updates, mut ticks, mut last_static) = (0u64, 0u64, 0u64);
    let mut last_scene = Scene::default();
    while !terminating() {
        let Some(tick) = clock.wait() else { break };
        let now = tick.woke_ns;
        let mut reports: Vec<Diagnostics> = Vec::new();
        tap.drain::<anyhow::Error>(now, |o| {
            if channels[o.index].has_sinks() {
                channels[o.index].log(o.cdr);
                forwarded[o.index] += 1;
            }
            match o.topic {
                t if t == topics::TRUTH => latest.truth = from_cdr(o.cdr),
                t if t == topics::ESTIMATE => latest.estimate = from_cdr(o.cdr),
                t if t == topics::REFERENCE => latest.reference = from_cdr(o.cdr),
                t if t == topics::ROTORS => latest.rotors = from_cdr(o.cdr),
                t if t == topics::DIAGNOSTICS => reports.extend(from_cdr::<Diagnostics>(o.cdr)),
                _ => {}
            }
            Ok(())
        })?;
        ticks += 1;
        if latency.has_sinks() {
            for d in &reports {
                let name = String::from_utf8_lossy(&d.process)
                    .trim_end_matches('\0')
                    .to_string();
                let l = d.latency_us;
                latency.log(
                    serde_json::json!({"process": name, "p50_us": l[0], "p99_us": l[1],
                        "p999_us": l[2], "p9999_us": l[3], "max_us": l[4]})
                    .to_string()
                    .as_bytes(),
                );
            }
        }
        if let (Some(r), true) = (latest.reference.as_ref(), errors.has_sinks()) {
            let actual = match (latest.truth.as_ref(), latest.estimate.as_ref(), r.mode) {
                (Some(t), _, 1) => Some([t.contact[0], t.contact[1], t.psi]),
                (None, Some(e), 1) => Some([e.contact[0], e.contact[1], e.psi]),
                (Some(t), _, _) => Some(t.omega),
                (None, Some(e), _) => Some(e.omega),
                _ => None,
            };
            if let Some(a) = actual {
                let e: Vec<f64> = (0..3).map(|k| r.value[k] - a[k]).collect();
                let norm = if r.mode == 1 {
                    Vector2::new(e[0], e[1]).norm()
                } else {
                    Vector3::new(e[0], e[1], e[2]).norm()
                };
                errors.log(
                    serde_json::json!({"t": r.sample_time_s, "e": e, "norm": norm})
                        .to_string()
                        .as_bytes(),
                );
            }
        }
        if ticks % scene_every == 0 {
            let mut s = moving_scene(
                run,
                &terrain,
                latest.truth.as_ref(),
                latest.estimate.as_ref(),
                latest.rotors.as_ref(),
                &mut trail,
            )?;
            // The terrain and the reference once a second, for clients
            // that join late (the entities have no lifetime).
            if now.saturating_sub(last_static) >= 1_000_000_000 {
                last_static = now;
                s.terrain = Some(fixed.terrain.clone());
                if let Some(r) = &fixed.reference {
                    s.lines.push(r.clone());
                }
            }
            if scene.has_sinks() {
                scene.log(&scene_update(&s));
                scene_updates += 1;
            }
            last_scene = s;
        }
    }
    // The last scene as a picture, with the terrain and the reference.
    last_scene.terrain = Some(fixed.terrain.clone());
    // The reference under the actual path, which lies on it once tracked.
    if let Some(r) = fixed.reference.clone() {
        last_scene.lines.insert(0, r);
    }
    crate::plot::scene_svg(
        &run.out_dir.join("scene.svg"),
        &format!("{} — the scene the live view sends", run.scenario_name),
        &last_scene,
        fixed.bounds,
    )?;
    server.stop().wait_blocking();
    let mut r = ServiceResult::new(Process::Foxglove.name(), realtime);
    let mut totals = [0u64; 4];
    let mut per_topic = std::collections::BTreeMap::new();
    for ((topic, c), fwd) in tap.counts().zip(forwarded) {
        let k = topic.replace('/', "_");
        per_topic.insert(format!("{k}.forwarded"), fwd);
        per_topic.insert(format!("{k}.missed"), c.missed);
        // Handed on while no client listened counts as decimated too.
        let dec = c.decimated + (c.delivered - fwd);
        for (t, v) in totals.iter_mut().zip([c.received, fwd, dec, c.missed]) {
            *t += v;
        }
    }
    r.set_counts(&FoxgloveCounts {
        received: totals[0],
        forwarded: totals[1],
        decimated: totals[2],
        missed: totals[3],
        scene_updates,
        clients_connected: clients.connected.load(Ordering::Relaxed),
        subscriptions: clients.subscriptions.load(Ordering::Relaxed),
        per_topic,
    });
    r.notes.push(format!("ws://{addr}"));
    Ok(r.write(&run.out_dir, started)?)
}

/// The run folder's `foxglove.addr`, once the live view wrote it.
pub fn addr_file(out: &std::path::Path) -> PathBuf {
    out.join("foxglove.addr")
}

/// The channels the live view advertises: every recorded service, then
/// the scene and the JSON plots.
pub fn channels() -> Vec<String> {
    OBSERVED
        .iter()
        .map(|t| format!("/{t}"))
        .chain(["/scene", "/errors", "/latency"].map(String::from))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rollo_interfaces::schema::Message;
    use rollo_interfaces::with_topic_type;

    /// The layout in `deploy/foxglove/` opens panels on channels the live
    /// view advertises, and its plots name fields those channels have.
    #[test]
    fn the_layout_names_only_channels_and_fields_the_live_view_sends() {
        let layout: serde_json::Value = serde_json::from_str(include_str!(
            "../../../../deploy/foxglove/rollo-layout.json"
        ))
        .expect("the layout is JSON");
        let panels = layout["configById"].as_object().unwrap();
        let known = channels();
        let mut checked = 0;
        for (id, cfg) in panels {
            let mut paths: Vec<String> = cfg["paths"]
                .as_array()
                .map(|a| {
                    a.iter()
                        .map(|p| p["value"].as_str().unwrap().to_string())
                        .collect()
                })
                .unwrap_or_default();
            paths.extend(cfg["topicPath"].as_str().map(String::from));
            if let Some(t) = cfg["topics"].as_object() {
                paths.extend(t.keys().cloned());
            }
            for p in paths {
                // "/topic{filter}.field[k]" → topic and the field's name.
                let end = p.find(['{', '.']).unwrap_or(p.len());
                let topic = &p[..end];
                assert!(
                    known.iter().any(|k| k == topic),
                    "{id}: {topic} is not sent"
                );
                let field = p[end..]
                    .split_once('.')
                    .map(|(_, f)| f.split(['[', '.']).next().unwrap().to_string());
                if let Some(field) = field {
                    let names: Vec<&str> = match topic {
                        "/errors" => vec!["t", "e", "norm"],
                        "/latency" => vec![
                            "process", "p50_us", "p99_us", "p999_us", "p9999_us", "max_us",
                        ],
                        t => {
                            macro_rules! names {
                                ($t:ty) => {
                                    <$t as Message>::fields().iter().map(|f| f.name).collect()
                                };
                            }
                            with_topic_type!(&t[1..], names, vec![])
                        }
                    };
                    assert!(
                        names.contains(&field.as_str()),
                        "{id}: {topic} has no field {field}"
                    );
                }
                checked += 1;
            }
        }
        assert!(checked >= 10, "{checked} references");
        assert!(panels.contains_key("3D!rollo-scene"));
    }
}
