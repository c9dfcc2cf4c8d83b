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
use foxglove::messages::{
    ArrowPrimitive, Color, LinePrimitive, Point3, Pose, Quaternion, SceneEntity, SceneUpdate,
    SpherePrimitive, TriangleListPrimitive, Vector3 as FVector3, line_primitive,
};
use foxglove::{
    Channel, ChannelBuilder, Context as FoxContext, RawChannel, Schema, WebSocketServer,
};
use nalgebra::{UnitQuaternion, Vector2, Vector3};
use rollo_interfaces::schema::from_cdr;
use rollo_interfaces::topic_types::{self, OBSERVED};
use rollo_interfaces::{
    ControlReference, Diagnostics, RotorCommand, StateEstimate, TrueState, topics,
};
use rollo_model::terrain::Terrain;
use rollo_runtime::clock::{FixedRate, now_ns};
use rollo_runtime::config::RunConfig;
use rollo_runtime::counts::FoxgloveCounts;
use rollo_runtime::ipc::SetNode;
use rollo_runtime::lifecycle::{ready_and_wait_for_start, terminating};
use rollo_runtime::observe::{Rate, Tap};
use rollo_runtime::process::Process;
use rollo_runtime::results::ServiceResult;
use rollo_scene::{ArrowScale, Bounds, RobotState, Scene, Trail};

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

fn point(p: [f64; 3]) -> Point3 {
    Point3 {
        x: p[0],
        y: p[1],
        z: p[2],
    }
}

fn colour(c: rollo_scene::Rgba) -> Color {
    Color {
        r: c.0[0],
        g: c.0[1],
        b: c.0[2],
        a: c.0[3],
    }
}

fn pose(p: [f64; 3], q: [f64; 4]) -> Pose {
    Pose {
        position: Some(FVector3 {
            x: p[0],
            y: p[1],
            z: p[2],
        }),
        orientation: Some(Quaternion {
            w: q[0],
            x: q[1],
            y: q[2],
            z: q[3],
        }),
    }
}

/// A scene as Foxglove's SceneUpdate: one entity per part, in frame `world`.
pub fn scene_update(scene: &Scene) -> SceneUpdate {
    let entity = |id: &str| SceneEntity {
        frame_id: "world".into(),
        id: id.into(),
        ..SceneEntity::default()
    };
    let mut entities = Vec::new();
    if let Some(m) = &scene.terrain {
        let mut e = entity("terrain");
        e.triangles.push(TriangleListPrimitive {
            pose: Some(pose([0.0; 3], [1.0, 0.0, 0.0, 0.0])),
            points: m.vertices.iter().copied().map(point).collect(),
            color: None,
            colors: m.colors.iter().copied().map(colour).collect(),
            indices: m.triangles.iter().flatten().copied().collect(),
        });
        entities.push(e);
    }
    for l in &scene.lines {
        let mut e = entity(l.id);
        e.lines.push(LinePrimitive {
            r#type: line_primitive::Type::LineStrip as i32,
            pose: Some(pose([0.0; 3], [1.0, 0.0, 0.0, 0.0])),
            thickness: l.width,
            scale_invariant: false,
            points: l.points.iter().copied().map(point).collect(),
            color: Some(colour(l.color)),
            colors: Vec::new(),
            indices: Vec::new(),
        });
        entities.push(e);
    }
    for b in &scene.balls {
        let mut e = entity(b.id);
        e.spheres.push(SpherePrimitive {
            pose: Some(pose(b.centre, b.orientation)),
            size: Some(FVector3 {
                x: 2.0 * b.radius,
                y: 2.0 * b.radius,
                z: 2.0 * b.radius,
            }),
            color: Some(colour(b.color)),
        });
        entities.push(e);
    }
    if !scene.arrows.is_empty() {
        let mut e = entity("arrows");
        for a in &scene.arrows {
            let d = Vector3::from(a.to) - Vector3::from(a.from);
            let len = d.norm();
            // A Foxglove arrow points along its pose's +x.
            let q = UnitQuaternion::rotation_between(&Vector3::x(), &d).unwrap_or_else(|| {
                UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::PI)
            });
            let head = (0.25 * len).min(0.08);
            e.arrows.push(ArrowPrimitive {
                pose: Some(pose(a.from, [q.w, q.i, q.j, q.k])),
                shaft_length: len - head,
                shaft_diameter: 0.012,
                head_length: head,
                head_diameter: 0.03,
                color: Some(colour(a.color)),
            });
        }
        entities.push(e);
    }
    SceneUpdate {
        deletions: Vec::new(),
        entities,
    }
}

/// The parts of the scene that do not move: the terrain mesh and the
/// reference path.
pub struct StaticScene {
    /// The terrain mesh.
    pub terrain: rollo_scene::Mesh,
    /// The reference path on the terrain (none for an angular-velocity law).
    pub reference: Option<rollo_scene::Polyline>,
    /// Where the mesh is.
    pub bounds: Bounds,
}

/// The terrain mesh over the reference path and the start (4 m around it),
/// and the path itself, for `run`'s scenario on the terrain the set serves.
pub fn static_scene(run: &RunConfig) -> Result<StaticScene> {
    let scenario = run.scenario()?;
    let terrain = rollo_terrain_map::served(run, &scenario.terrain)?;
    let path = rollo_scene::reference_path(&scenario.law, scenario.duration, 0.02);
    let mut around = path.clone().unwrap_or_default();
    around.push(scenario.initial_contact);
    let bounds = Bounds::around(&around, 2.0).expect("at least the start");
    Ok(StaticScene {
        terrain: rollo_scene::terrain_mesh(&terrain, bounds, 61),
        reference: path.map(|p| rollo_scene::Polyline {
            id: "reference-path",
            points: rollo_scene::on_terrain(&terrain, &p, 0.01),
            color: rollo_scene::Rgba([0.1, 0.2, 0.9, 1.0]),
            width: 0.02,
        }),
        bounds,
    })
}

/// The moving parts from the latest true state (the estimate without a
/// plant) and rotor command.
pub fn moving_scene(
    run: &RunConfig,
    terrain: &dyn Terrain,
    truth: Option<&TrueState>,
    estimate: Option<&StateEstimate>,
    rotors: Option<&RotorCommand>,
    trail: &mut Trail,
) -> Result<Scene> {
    let scenario = run.scenario()?;
    let (centre, q, contact, normal_force) = match (truth, estimate) {
        (Some(t), _) => (t.centre, t.orientation, t.contact, t.normal_force),
        (None, Some(e)) => (e.centre, e.orientation, e.contact, f64::NAN),
        (None, None) => return Ok(Scene::default()),
    };
    let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]));
    let c = Vector3::from(contact);
    let normal = terrain.jet(c.x, c.y).map_or(Vector3::z(), |j| {
        Vector3::new(-j.hx, -j.hy, 1.0).normalize()
    });
    trail.push([c.x, c.y, c.z + 0.01]);
    let state = RobotState {
        centre: Vector3::from(centre),
        orientation: q,
        contact: c,
        normal,
        normal_force,
        thrust: rotors.map_or([f64::NAN; 6], |r| r.thrust),
    };
    let (balls, arrows) = rollo_scene::robot(
        &state,
        scenario.body.radius,
        &scenario.rotors,
        ArrowScale {
            metres_per_newton: 0.05,
            axis_length: scenario.body.radius * 1.4,
        },
    );
    Ok(Scene {
        terrain: None,
        lines: vec![rollo_scene::Polyline {
            id: "actual-path",
            points: trail.points(),
            color: rollo_scene::Rgba([0.9, 0.15, 0.1, 1.0]),
            width: 0.02,
        }],
        balls,
        arrows,
    })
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
    r.write(&run.out_dir, started)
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
        let layout: serde_json::Value =
            serde_json::from_str(include_str!("../../../deploy/foxglove/rollo-layout.json"))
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

    #[test]
    fn a_scene_becomes_one_entity_per_part_in_the_world_frame() {
        let s = Scene {
            terrain: Some(rollo_scene::Mesh {
                vertices: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.5]],
                triangles: vec![[0, 1, 2]],
                colors: vec![rollo_scene::Rgba([1.0, 0.0, 0.0, 1.0]); 3],
                grid: None,
            }),
            lines: vec![],
            balls: vec![],
            arrows: vec![rollo_scene::Arrow {
                id: "a".into(),
                from: [1.0, 2.0, 3.0],
                to: [1.0, 2.0, 5.0],
                color: rollo_scene::Rgba([0.0, 0.0, 1.0, 1.0]),
            }],
        };
        let u = scene_update(&s);
        assert_eq!(u.entities.len(), 2);
        assert!(u.entities.iter().all(|e| e.frame_id == "world"));
        let t = &u.entities[0].triangles[0];
        assert_eq!(t.indices, vec![0, 1, 2]);
        assert_eq!(t.points[2].z, 0.5);
        // An arrow along +z: its pose turns +x onto +z, shaft and head add up.
        let a = &u.entities[1].arrows[0];
        let q = a.pose.unwrap().orientation.unwrap();
        let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q.w, q.x, q.y, q.z));
        assert!((q * Vector3::x() - Vector3::z()).norm() < 1e-12);
        assert!((a.shaft_length + a.head_length - 2.0).abs() < 1e-12);
    }
}
