//! `rollo-ros2`: the set as a ROS 2 participant on DDS, by the
//! deployment's `[ros2]` (`rollo up --ros2`). What ROS 2 is lives in
//! `rollo-ros2-msgs` (messages, names, QoS, time, conversions) and the DDS
//! participant in `rollo-dds` (shared with the PX4 driver); this process
//! only wires them to the set:
//!
//! - **Out**, through the set's observer tap ([`Tap`], the newest sample at
//!   each look, every 10 ms): the estimate as `nav_msgs/Odometry` and as
//!   `/tf` (`odom` → `base_link`), its contact point, the IMU samples, the
//!   rotor commands and every process's diagnostics; `/tf_static` the
//!   rotors' frames once, transient-local. Stamps are the samples' own
//!   times as ROS time ([`RosClock`]).
//! - **In**: `geometry_msgs/PoseWithCovarianceStamped` pose fixes, checked
//!   as every fix ([`inbound::fix`]) and published on the set's fix topic
//!   (the estimator fuses them through its delayed-fix path); `nav_msgs/Path`
//!   of timed poses, checked as every waypoint command
//!   ([`inbound::waypoints`]) and published for the controller, which
//!   takes it as its next trajectory; everything else is counted and
//!   dropped. Nothing reaches the chain's IMU, wrench
//!   or rotor topics.
//!
//! It runs under the normal scheduler at nice 10 off the chain's core, like
//! the recorder; the chain never waits on it.

use anyhow::{Context, Result, anyhow};
use rollo_dds::{Participant, Writer};
use rollo_interfaces::schema::from_cdr;
use rollo_interfaces::{
    Diagnostics, Header as SetHeader, ImuSample, PositionFix, RotorCommand, StateEstimate,
    WaypointCommand, topics,
};
use rollo_ros2_msgs::convert::{self, DiagnosticLevels, Frames};
use rollo_ros2_msgs::inbound::{self, FixRefusal, PathRefusal};
use rollo_ros2_msgs::msgs::{
    DiagnosticArray, Float64MultiArray, Header, Imu, Odometry, Path, PointStamped,
    PoseWithCovarianceStamped, RosMessage, TFMessage, TransformStamped,
};
use rollo_ros2_msgs::names::{self, Qos, dds_topic};
use rollo_ros2_msgs::time::RosClock;
use rollo_runtime::clock::now_ns;
use rollo_runtime::config::RunConfig;
use rollo_runtime::counts::Ros2Counts;
use rollo_runtime::ipc::wait_fds_until;
use rollo_runtime::lifecycle::terminating;
use rollo_runtime::observe::{Rate, Tap};
use rollo_runtime::process::Process;
use rollo_runtime::service::ProcessContext;
use std::collections::BTreeMap;

/// This process of the set.
pub const PROCESS: Process = Process::Ros2;

/// How often the bridge takes what the set's services hold (ns).
const LOOK_EVERY_NS: u64 = 10_000_000;

/// One outbound ROS topic: its writer and how many it wrote.
struct Out {
    writer: Writer,
    written: u64,
}

impl Out {
    fn open<M: RosMessage>(dds: &mut Participant, name: &str, qos: Qos) -> Result<Self> {
        let topic = dds_topic(name)?;
        Ok(Self {
            writer: dds.writer(&topic, M::DDS_TYPE, qos)?,
            written: 0,
        })
    }

    fn write<M: RosMessage>(&mut self, m: &M) -> Result<()> {
        self.writer.write(m.encode())?;
        self.written += 1;
        Ok(())
    }
}

/// What an inbound topic counted: let in, not the type, and refused by
/// reason (the names of `ros2.json`'s `in.{fix,path}.*` counters).
#[derive(Debug, Default)]
struct InCounts {
    admitted: u64,
    undecodable: u64,
    big_endian: u64,
    refused: BTreeMap<String, u64>,
}

impl InCounts {
    fn refuse(&mut self, reason: &str) {
        *self.refused.entry(format!("refused_{reason}")).or_default() += 1;
    }

    /// The body of a sample as `M`, or `None` (counted).
    fn decode<M: RosMessage>(&mut self, b: &rollo_dds::Body) -> Option<M> {
        if !b.little_endian {
            self.big_endian += 1;
            return None;
        }
        let m = M::decode(&b.bytes).ok();
        if m.is_none() {
            self.undecodable += 1;
        }
        m
    }

    fn report(&self, into: &mut BTreeMap<String, u64>, topic: &str) {
        into.insert(format!("in.{topic}.admitted"), self.admitted);
        into.insert(format!("in.{topic}.undecodable"), self.undecodable);
        into.insert(format!("in.{topic}.big_endian"), self.big_endian);
        for (k, v) in &self.refused {
            into.insert(format!("in.{topic}.{k}"), *v);
        }
    }
}

fn fix_reason(r: FixRefusal) -> &'static str {
    match r {
        FixRefusal::Frame => "frame",
        FixRefusal::Stamp => "stamp",
        FixRefusal::Contract(why) => why.name(),
    }
}

fn path_reason(r: PathRefusal) -> &'static str {
    match r {
        PathRefusal::Frame => "frame",
        PathRefusal::Stamp => "stamp",
        PathRefusal::TooMany => "too_many_poses",
        PathRefusal::Contract(why) => why.name(),
    }
}

/// The rotors' frames (`base_link` → `rotor_i`): each at its hub, its z
/// axis along the thrust axis.
fn rotor_frames(
    cfg: &RunConfig,
    stamp: rollo_ros2_msgs::msgs::Time,
    f: &Frames,
) -> Result<TFMessage> {
    use nalgebra::{UnitQuaternion, Vector3};
    let scenario = cfg.scenario()?;
    let transforms = scenario
        .rotors
        .rotors
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let q = UnitQuaternion::rotation_between(&Vector3::z(), &r.axis).unwrap_or_else(|| {
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
            });
            TransformStamped {
                header: Header {
                    stamp: stamp.clone(),
                    frame_id: f.base_link.clone(),
                },
                child_frame_id: format!("rotor_{i}"),
                transform: rollo_ros2_msgs::msgs::Transform {
                    translation: rollo_ros2_msgs::msgs::Vector3 {
                        x: r.position.x,
                        y: r.position.y,
                        z: r.position.z,
                    },
                    rotation: convert::quaternion([q.w, q.i, q.j, q.k]),
                },
            }
        })
        .collect();
    Ok(TFMessage { transforms })
}

/// The most poses of a reference path, and their spacing in time (s).
const REFERENCE_POSES: usize = 2000;
const REFERENCE_STEP_S: f64 = 0.1;

/// The contact point's reference `at(t)` from `from_s` to `until_s`
/// (scenario time, s) as `(t, x, y, z)`, z on the scenario's terrain;
/// `None` if it is no trajectory (an angular-velocity law has no path).
fn reference_points(
    at: impl Fn(f64) -> rollo_model::control::Target,
    from_s: f64,
    until_s: f64,
    terrain: &dyn rollo_model::terrain::Terrain,
) -> Option<Vec<(f64, f64, f64, f64)>> {
    let n =
        (((until_s - from_s) / REFERENCE_STEP_S).ceil().max(1.0) as usize).min(REFERENCE_POSES - 1);
    (0..=n)
        .map(|k| {
            let t = (from_s + k as f64 * REFERENCE_STEP_S).min(until_s);
            match at(t) {
                rollo_model::control::Target::Trajectory(g) => {
                    let (x, y) = (g.theta.x, g.theta.y);
                    let z = terrain.jet(x, y).map_or(0.0, |j| j.h);
                    Some((t, x, y, z))
                }
                rollo_model::control::Target::AngularVelocity(_) => None,
            }
        })
        .collect()
}

rollo_runtime::service!(
    /// The ROS 2 bridge as a process of the set.
    Ros2Service,
    PROCESS,
    run
);

/// Runs the bridge of `cfg`'s set until termination.
pub fn run(ctx: &ProcessContext) -> Result<()> {
    let cfg = &ctx.cfg;
    let node = &ctx.node;
    let c = cfg.deployment.ros2.clone();
    // Below everything else on its core, as the recorder.
    let _ = rustix::process::setpriority_process(None, 10);
    let frames = c.frames();
    let t = &c.topics;
    let mut dds = Participant::new(c.domain_id, &c.interface_addresses)?;
    let mut odom = Out::open::<Odometry>(&mut dds, &t.odom, names::DEFAULT)?;
    let mut tf = Out::open::<TFMessage>(&mut dds, "/tf", names::TF)?;
    let mut tf_static = Out::open::<TFMessage>(&mut dds, "/tf_static", names::TF_STATIC)?;
    let mut contact = Out::open::<PointStamped>(&mut dds, &t.contact, names::DEFAULT)?;
    let mut imu = Out::open::<Imu>(&mut dds, &t.imu, names::SENSOR_DATA)?;
    let mut rotors = Out::open::<Float64MultiArray>(&mut dds, &t.rotors, names::DEFAULT)?;
    let mut diagnostics = Out::open::<DiagnosticArray>(&mut dds, &t.diagnostics, names::DEFAULT)?;
    let mut reference = Out::open::<Path>(&mut dds, &t.reference, names::LATCHED)?;
    // Best effort: matches ROS publishers of either reliability.
    let mut fixes_in = if c.fixes_in {
        Some(dds.reader(
            &dds_topic(&t.fix)?,
            PoseWithCovarianceStamped::DDS_TYPE,
            names::SENSOR_DATA,
        )?)
    } else {
        None
    };
    let mut paths_in = if c.paths_in {
        Some(dds.reader(&dds_topic(&t.path)?, Path::DDS_TYPE, names::SENSOR_DATA)?)
    } else {
        None
    };

    let mut tap = Tap::new();
    tap.subscribe(node, topics::ESTIMATE, Rate::AtMost(c.odom_rate_hz))?;
    tap.subscribe(node, topics::IMU, Rate::AtMost(c.imu_rate_hz))?;
    tap.subscribe(node, topics::ROTORS, Rate::AtMost(c.rotors_rate_hz))?;
    tap.subscribe(node, topics::DIAGNOSTICS, Rate::Every)?;
    // The raw services after the four above: as rollo_msgs types, their
    // bytes the set's own CDR (the .msg layout is the struct's).
    const RAW_FROM: usize = 4;
    let mut raw = Vec::new();
    for topic in &c.raw {
        tap.subscribe(node, topic, Rate::AtMost(c.raw_rate_hz))?;
        let name = rollo_interfaces::topic_types::struct_name(topic).expect("checked by [ros2]");
        let ty = format!(
            "{}::msg::dds_::{name}_",
            rollo_interfaces::ros_msgs::PACKAGE
        );
        let ros = rollo_ros2_msgs::Ros2Config::raw_name(topic);
        raw.push((
            ros.clone(),
            dds.writer(&dds_topic(&ros)?, &ty, names::SENSOR_DATA)?,
            0u64,
        ));
    }
    let fix_pub = node.publisher::<PositionFix>(topics::POSITION)?;
    let path_pub = node.publisher::<WaypointCommand>(rollo_interfaces::waypoints::TOPIC)?;
    let static_frames = rotor_frames(cfg, Default::default(), &frames)?;
    let scenario = cfg.scenario()?;
    eprintln!(
        "rollo-ros2: ROS 2 domain {}, {} → {}, out {} {} {} {} {} /tf /tf_static{}",
        c.domain_id,
        frames.odom,
        frames.base_link,
        t.odom,
        t.imu,
        t.contact,
        t.rotors,
        t.diagnostics,
        if c.fixes_in {
            format!(", in {}", t.fix)
        } else {
            String::new()
        }
    );

    let epoch = ctx.wait_for_start()?;
    let (before, real, after) = (
        now_ns(),
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as u64),
        now_ns(),
    );
    let clock = RosClock::from_readings(before, real, after);
    let mut stamped = static_frames;
    for tr in &mut stamped.transforms {
        tr.header.stamp = clock.stamp(now_ns());
    }
    tf_static.write(&stamped)?;
    // The scenario's reference, each pose stamped when it is due (the
    // governor, when on, reaches them later).
    let due = |t: f64| clock.stamp(epoch + (t.max(0.0) * 1e9) as u64);
    if let Some(points) = reference_points(
        |t| scenario.law.target_at(t),
        0.0,
        scenario.duration,
        &scenario.terrain,
    ) {
        reference.write(&convert::reference_path(&points, due, &frames))?;
    }

    let mut levels = DiagnosticLevels::default();
    let (mut fixes, mut paths) = (InCounts::default(), InCounts::default());
    let mut fix_seq = 0u64;
    let mut looks = 0u64;
    let mut next_look = epoch.max(now_ns());
    while !terminating() {
        // What DDS holds, without blocking: a wake-up is never lost.
        dds.clear()?;
        if let Some(r) = fixes_in.as_mut() {
            while let Some(b) = r.take() {
                let Some(p) = fixes.decode::<PoseWithCovarianceStamped>(&b) else {
                    continue;
                };
                let now = now_ns();
                let origin = clock.monotonic(&p.header.stamp);
                let sample_time_s = origin.map_or(0.0, |o| o.saturating_sub(epoch) as f64 * 1e-9);
                match inbound::fix(&p, &frames, origin, sample_time_s, now) {
                    Ok(mut m) => {
                        fix_seq += 1;
                        m.header = SetHeader::new(fix_seq, now, m.header.origin_ns);
                        fix_pub
                            .send_copy(m)
                            .map_err(|e| anyhow!("publishing a fix: {e:?}"))?;
                        fixes.admitted += 1;
                    }
                    Err(why) => fixes.refuse(fix_reason(why)),
                }
            }
        }
        if let Some(r) = paths_in.as_mut() {
            while let Some(b) = r.take() {
                let Some(p) = paths.decode::<Path>(&b) else {
                    continue;
                };
                let now = now_ns();
                // The path starts at its first pose's stamp, a time of this set.
                let start = p
                    .poses
                    .first()
                    .and_then(|q| clock.monotonic(&q.header.stamp))
                    .filter(|s| *s >= epoch);
                let start_time_s = start.map_or(0.0, |s| (s - epoch) as f64 * 1e-9);
                let id = u32::try_from(paths.admitted + 1).unwrap_or(u32::MAX);
                match inbound::waypoints(&p, &frames, start, start_time_s, id, now) {
                    Ok(mut m) => {
                        m.header = SetHeader::new(u64::from(id), now, now);
                        path_pub
                            .send_copy(m)
                            .map_err(|e| anyhow!("publishing a path: {e:?}"))?;
                        paths.admitted += 1;
                        // The new reference, as the controller will follow it.
                        if let Ok(w) = rollo_model::control::WaypointPath::new(&m.waypoints()) {
                            let r = rollo_model::control::TrajectoryReference::Waypoints(w);
                            let last = m.t[m.count as usize - 1];
                            let at = |t: f64| {
                                rollo_model::control::Target::Trajectory(r.at(t - start_time_s))
                            };
                            if let Some(points) = reference_points(
                                at,
                                start_time_s,
                                start_time_s + last,
                                &scenario.terrain,
                            ) {
                                reference.write(&convert::reference_path(&points, due, &frames))?;
                            }
                        }
                        eprintln!(
                            "rollo-ros2: path {id} of {} poses from t = {start_time_s:.3} s passed on",
                            p.poses.len()
                        );
                    }
                    Err(why) => paths.refuse(path_reason(why)),
                }
            }
        }
        let now = now_ns();
        if now >= next_look {
            looks += 1;
            let mut statuses = Vec::new();
            tap.drain::<anyhow::Error>(now, |o| {
                let stamp = clock.stamp(o.header.origin_ns);
                if let Some((_, w, n)) = o.index.checked_sub(RAW_FROM).map(|i| &mut raw[i]) {
                    w.write(o.cdr[4..].to_vec())?;
                    *n += 1;
                    return Ok(());
                }
                match o.topic {
                    x if x == topics::ESTIMATE => {
                        let e: StateEstimate = from_cdr(o.cdr).context("an estimate")?;
                        odom.write(&convert::odometry(&e, stamp.clone(), &frames))?;
                        tf.write(&TFMessage {
                            transforms: vec![convert::transform(&e, stamp.clone(), &frames)],
                        })?;
                        contact.write(&convert::contact(&e, stamp, &frames))?;
                    }
                    x if x == topics::IMU => {
                        let s: ImuSample = from_cdr(o.cdr).context("an IMU sample")?;
                        imu.write(&convert::imu(&s, stamp, &frames))?;
                    }
                    x if x == topics::ROTORS => {
                        let r: RotorCommand = from_cdr(o.cdr).context("a rotor command")?;
                        rotors.write(&convert::rotors(&r))?;
                    }
                    _ => {
                        let d: Diagnostics = from_cdr(o.cdr).context("diagnostics")?;
                        statuses.push(levels.status(&d, &cfg.prefix));
                    }
                }
                Ok(())
            })?;
            if !statuses.is_empty() {
                diagnostics.write(&DiagnosticArray {
                    header: Header {
                        stamp: clock.stamp(now),
                        frame_id: String::new(),
                    },
                    status: statuses,
                })?;
            }
            // The next look on the grid, skipping those a stall missed.
            next_look += LOOK_EVERY_NS * ((now - next_look) / LOOK_EVERY_NS + 1);
        }
        wait_fds_until(&[dds.wait_fd()], next_look);
    }

    let mut per_topic = BTreeMap::new();
    // ROS time − CLOCK_MONOTONIC, the one offset of every stamp (ns; the
    // system clock is after boot, so it is positive).
    let ros_time_offset_ns = u64::try_from(clock.offset_ns()).unwrap_or(0);
    for (name, o) in [
        ("odom", &mut odom),
        ("tf", &mut tf),
        ("tf_static", &mut tf_static),
        ("contact", &mut contact),
        ("imu", &mut imu),
        ("rotors", &mut rotors),
        ("diagnostics", &mut diagnostics),
        ("reference", &mut reference),
    ] {
        per_topic.insert(format!("out.{name}.written"), o.written);
        per_topic.insert(format!("out.{name}.matched"), o.writer.matched() as u64);
    }
    for (name, w, n) in &mut raw {
        per_topic.insert(format!("out.raw.{name}.written"), *n);
        per_topic.insert(format!("out.raw.{name}.matched"), w.matched() as u64);
    }
    for (i, (topic, tc)) in tap.counts().enumerate() {
        let k = if i < RAW_FROM {
            format!("tap.{topic}")
        } else {
            format!("tap.raw.{topic}")
        };
        per_topic.insert(format!("{k}.received"), tc.received);
        per_topic.insert(format!("{k}.missed"), tc.missed);
    }
    fixes.report(&mut per_topic, "fix");
    paths.report(&mut per_topic, "path");
    if let Some(rd) = fixes_in.as_mut() {
        per_topic.insert("in.fix.matched".into(), rd.matched() as u64);
    }
    if let Some(rd) = paths_in.as_mut() {
        per_topic.insert("in.path.matched".into(), rd.matched() as u64);
    }
    let mut r = ctx.result();
    r.set_counts(&Ros2Counts {
        looks,
        ros_time_offset_ns,
        per_topic,
    });
    Ok(ctx.write(r)?)
}
