//! The set on ROS 2, tried as a ROS 2 user would: a ROS 2 side on PyPI
//! `cyclonedds` (another DDS implementation than ours, with ROS 2's type
//! names and rclcpp's default QoS, `tests/ros2/ros2_side.py`) beside
//! `rollo up --ros2`, both in a network namespace of their own with only
//! loopback (no DDS packet leaves the machine). The run is recorded, and
//! what the ROS 2 side received is compared with the recording.

mod common;

use std::path::Path;
use std::process::Stdio;

use nalgebra::{UnitQuaternion, Vector3};
use rollo_interfaces::schema::from_cdr;
use rollo_interfaces::{ImuSample, RotorCommand, StateEstimate, topics};
use rollo_runtime::counts::{ControllerCounts, EstimatorCounts, Ros2Counts};
use rollo_runtime::results::ServiceResult;
use serde_json::Value;

const ROS2_EXE: &str = env!("CARGO_BIN_EXE_ros2-under-test");

fn v3(v: &Value) -> [f64; 3] {
    let a = v.as_array().unwrap();
    [0, 1, 2].map(|i| a[i].as_f64().unwrap())
}

fn v4(v: &Value) -> [f64; 4] {
    let a = v.as_array().unwrap();
    [0, 1, 2, 3].map(|i| a[i].as_f64().unwrap())
}

fn recorded<T: rollo_interfaces::schema::Message>(
    rec: &rollo::recording::Recording,
    topic: &str,
) -> Vec<T> {
    rec.messages
        .iter()
        .filter(|m| m.topic == topic)
        .map(|m| from_cdr::<T>(&m.data).unwrap())
        .collect()
}

#[test]
fn a_ros_2_side_sees_odometry_tf_imu_contact_rotors_and_diagnostics_and_its_fixes_are_checked() {
    if !common::netns::possible() {
        return;
    }
    let Some(py) = common::python::with_packages(&[("cyclonedds==11.0.1", "cyclonedds")]) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let prefix = format!("ros2t{}", std::process::id());
    let up = d.join("up");
    let rec = d.join("run.mcap");
    let script = format!(
        "{env}{py} {side} --domain 0 --out {d}/seen.json --duration 120 --rollo-msgs {msgs} > {d}/side.log 2>&1 & S=$!; \
         while ! grep -q READY {d}/side.log; do sleep 0.05; done; \
         {rollo} up --ros2 --duration 4 --prefix {prefix} --record {rec} --out {up} \
           --set 'ros2.raw=[\"state/estimate\"]' > {d}/up.log 2>&1; \
         echo up=$?; kill -TERM $S; wait $S; echo side=$?",
        env = py.shell_env(),
        py = py.exe.display(),
        side = root.join("tests/ros2/ros2_side.py").display(),
        msgs = root.join("interfaces/ros2/rollo_msgs").display(),
        d = d.display(),
        rollo = common::ROLLO,
        rec = rec.display(),
        up = up.display(),
    );
    let o = common::netns::command(&script)
        .env("ROLLO_ROS2", ROS2_EXE)
        .stdout(Stdio::piped())
        .output()
        .unwrap();
    let shell = String::from_utf8_lossy(&o.stdout);
    let log = |f: &str| std::fs::read_to_string(d.join(f)).unwrap_or_default();
    assert!(
        shell.contains("up=0") && shell.contains("side=0"),
        "{shell}\n--- up.log\n{}\n--- side.log\n{}",
        log("up.log"),
        log("side.log")
    );
    let seen: Value = serde_json::from_str(&log("seen.json")).unwrap();
    let rec = rollo::recording::Recording::read(&rec).unwrap();
    let estimates: Vec<StateEstimate> = recorded(&rec, topics::ESTIMATE);
    let imus: Vec<ImuSample> = recorded(&rec, topics::IMU);
    let commands: Vec<RotorCommand> = recorded(&rec, topics::ROTORS);

    // Odometry: each message is the recorded estimate of its stamp (the
    // sample's own time, as ROS time by the bridge's one offset), field for
    // field with the frame conversion.
    let bridge = ServiceResult::read(&up, "ros2").unwrap();
    let bridge: Ros2Counts = bridge.counts();
    let offset = bridge.ros_time_offset_ns as i128;
    let real_now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos() as i128;
    let since_boot = rollo_runtime::clock::now_ns() as i128;
    assert!(
        (real_now - since_boot - offset).abs() < 1_000_000_000,
        "ROS time is the system clock"
    );
    let at = |m: &Value| (m["stamp_ns"].as_i64().unwrap() as i128 - offset) as u64;
    let odom = seen["odom"].as_array().unwrap();
    assert!(
        odom.len() >= 100,
        "{} odometry messages in 4 s at 50 Hz",
        odom.len()
    );
    for m in odom {
        assert_eq!(
            (m["frame"].as_str(), m["child"].as_str()),
            (Some("odom"), Some("base_link"))
        );
        let e = estimates
            .iter()
            .find(|e| e.header.origin_ns == at(m))
            .unwrap_or_else(|| panic!("odometry {m} is no recorded estimate"));
        assert_eq!(v3(&m["p"]), e.centre);
        let q = v4(&m["q"]);
        assert_eq!([q[3], q[0], q[1], q[2]], e.orientation);
        let r = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            e.orientation[0],
            e.orientation[1],
            e.orientation[2],
            e.orientation[3],
        ));
        let w = Vector3::from(e.omega);
        let v = w.cross(&(Vector3::from(e.centre) - Vector3::from(e.contact)));
        let (wb, vb) = (r.inverse() * w, r.inverse() * v);
        let close = |a: [f64; 3], b: Vector3<f64>| (Vector3::from(a) - b).norm() < 1e-12;
        assert!(close(v3(&m["angular"]), wb), "{m} against ω {w:?}");
        assert!(close(v3(&m["linear"]), vb), "{m} against v {v:?}");
        let pc = m["pose_covariance"].as_array().unwrap();
        assert_eq!(pc[0].as_f64().unwrap(), e.covariance[0]);
        assert_eq!(pc[14].as_f64().unwrap(), 0.0, "z is no state of its own");
    }

    // TF: odom → base_link at each odometry's stamp and pose, and the
    // rotors' static frames under base_link for a listener that joined late.
    let tf = seen["tf"].as_array().unwrap();
    assert_eq!(tf.len(), odom.len(), "one transform per odometry message");
    for (t, m) in tf.iter().zip(odom) {
        assert_eq!(
            (t["parent"].as_str(), t["child"].as_str()),
            (Some("odom"), Some("base_link"))
        );
        assert_eq!(t["stamp_ns"], m["stamp_ns"]);
        assert_eq!(t["t"], m["p"]);
    }
    let statics = seen["tf_static"].as_array().unwrap();
    let mut children: Vec<&str> = statics
        .iter()
        .map(|t| t["child"].as_str().unwrap())
        .collect();
    children.sort_unstable();
    assert_eq!(
        children,
        [
            "rotor_0", "rotor_1", "rotor_2", "rotor_3", "rotor_4", "rotor_5"
        ],
        "{statics:?}"
    );
    for t in statics {
        assert_eq!(t["parent"], "base_link");
        let arm = Vector3::from(v3(&t["t"])).norm();
        assert!(
            arm > 0.05 && arm < 1.0,
            "rotor hub at {arm} m from the centre"
        );
    }

    // The contact point, the IMU samples and the rotor commands: each a
    // recorded one, at its stamp.
    for c in seen["contact"].as_array().unwrap() {
        assert_eq!(c["frame"], "odom");
        let e = estimates
            .iter()
            .find(|e| e.header.origin_ns == at(c))
            .unwrap();
        assert_eq!(v3(&c["p"]), e.contact);
    }
    let imu = seen["imu"].as_array().unwrap();
    assert!(
        imu.len() >= 200,
        "{} IMU samples in 4 s at 100 Hz",
        imu.len()
    );
    for s in imu {
        assert_eq!(s["frame"], "base_link");
        assert_eq!(
            s["orientation_covariance0"], -1.0,
            "no orientation (REP 145)"
        );
        let m = imus.iter().find(|m| m.header.origin_ns == at(s)).unwrap();
        assert_eq!((v3(&s["gyro"]), v3(&s["accel"])), (m.gyro, m.accel));
    }
    let rotors = seen["rotors"].as_array().unwrap();
    assert!(rotors.len() >= 100, "{} rotor commands", rotors.len());
    for r in rotors {
        assert!(r["labels"][0].as_str().unwrap().starts_with("thrust_0_N,"));
        let data: Vec<f64> = r["data"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        assert_eq!(data.len(), 9);
        assert!(
            commands.iter().any(|c| c.thrust[..] == data[..6]),
            "{data:?}"
        );
    }

    // Diagnostics: every process of the set that reports them (the
    // terrain-map server publishes none), with its latency percentiles.
    let diagnostics = seen["diagnostics"].as_array().unwrap();
    for p in ["plant", "estimator", "controller", "allocator"] {
        let s = diagnostics
            .iter()
            .find(|s| s["name"] == format!("rollo/{p}"))
            .unwrap_or_else(|| panic!("no diagnostics of {p}"));
        assert_eq!(s["hardware_id"], prefix.as_str());
        assert!(s["keys"].as_array().unwrap().iter().any(|k| k == "p99_us"));
    }

    // Fixes: the good ones let in, the NaN and other-frame ones refused
    // and counted by reason, the thousand malformed ones counted as
    // undecodable; none of the refused reached the set. Best effort may
    // drop some on the way (the reader's QoS matches publishers of either
    // reliability), never more than it received.
    let sent = &seen["sent"];
    let r = bridge;
    let n = |k: &str| r.per_topic[k];
    let good = sent["good"].as_u64().unwrap();
    assert!(good >= 10, "{sent}");
    eprintln!(
        "ROS 2 side: {} odometry, {} IMU, {} rotors; fixes sent {sent}; bridge {:?}",
        odom.len(),
        imu.len(),
        rotors.len(),
        r.per_topic
    );
    assert!(
        n("in.fix.admitted") <= good && n("in.fix.admitted") * 10 >= good * 9,
        "{:?}",
        r.per_topic
    );
    assert!(n("in.fix.refused_non_finite") * 10 >= sent["nan"].as_u64().unwrap() * 9);
    assert!(n("in.fix.refused_frame") * 10 >= sent["frame"].as_u64().unwrap() * 9);
    assert!(
        n("in.fix.undecodable") >= 900 && n("in.fix.undecodable") <= 1000,
        "{:?}",
        r.per_topic
    );
    // What the bridge let in reached the estimator's delayed-fix path (ROS
    // stamps are the poses' own times, behind the IMU); nothing it refused
    // reached the estimator's input checks.
    let est: EstimatorCounts = ServiceResult::read_counts(&up).unwrap();
    assert!(
        est.async_fixes_fused * 10 >= n("in.fix.admitted") * 9,
        "{est:?}"
    );
    for (k, v) in &est.inputs {
        if k.starts_with("input.position.") && k != "input.position.sequence_gaps" {
            assert_eq!(*v, 0, "{k}");
        }
    }
    // The raw estimate as rollo_msgs/StateEstimate, read with the type its
    // .msg files declare: each the recorded estimate of its sequence number,
    // field for field.
    let raw = seen["raw_estimates"].as_array().unwrap();
    assert!(raw.len() >= 100, "{} raw estimates", raw.len());
    for m in raw {
        let e = estimates
            .iter()
            .find(|e| e.header.seq == m["seq"].as_u64().unwrap())
            .unwrap();
        let f = |k: &str| -> Vec<f64> {
            m[k].as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect()
        };
        assert_eq!(m["origin_ns"].as_u64().unwrap(), e.header.origin_ns);
        assert_eq!(m["sample_time_s"].as_f64().unwrap(), e.sample_time_s);
        assert_eq!(f("centre"), e.centre);
        assert_eq!(f("orientation"), e.orientation);
        assert_eq!(f("covariance"), e.covariance);
        assert_eq!(m["flags"].as_u64().unwrap(), u64::from(e.flags));
        assert_eq!(
            m["estimator_id"].as_u64().unwrap(),
            u64::from(e.estimator_id)
        );
    }

    // Paths: the good one passed on and taken by the controller as its
    // trajectory; the NaN, unordered and 33-pose ones refused by reason.
    let get = |k: &str| r.per_topic.get(k).copied().unwrap_or(0);
    assert_eq!(get("in.path.admitted"), 1, "{:?}", r.per_topic);
    assert_eq!(
        [
            get("in.path.refused_non_finite"),
            get("in.path.refused_malformed"),
            get("in.path.refused_too_many_poses")
        ],
        [1, 1, 1],
        "{:?}",
        r.per_topic
    );
    let ctl: ControllerCounts = ServiceResult::read_counts(&up).unwrap();
    assert_eq!((ctl.paths_taken, ctl.active_path_id), (1, 1), "{ctl:?}");
    // From the path's end on, the reference the controller follows is its
    // last waypoint, exactly (the spline holds its end point).
    let path = &seen["path"];
    let epoch: i128 = std::fs::read_to_string(up.join("started"))
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    let start_s = (path["start_ns"].as_i64().unwrap() as i128 - offset - epoch) as f64 * 1e-9;
    let last = path["points"].as_array().unwrap().last().unwrap();
    let end = [last[1].as_f64().unwrap(), last[2].as_f64().unwrap()];
    let references: Vec<rollo_interfaces::ControlReference> = recorded(&rec, topics::REFERENCE);
    let held: Vec<_> = references
        .iter()
        .filter(|c| c.sample_time_s > start_s + 2.0 + 0.002)
        .collect();
    assert!(
        held.len() > 100,
        "{} references after the path's end",
        held.len()
    );
    for c in &held {
        assert_eq!(
            [c.value[0], c.value[1]],
            end,
            "at t = {} s",
            c.sample_time_s
        );
    }
    // /rollo/reference: first the scenario's reference, each pose where the
    // controller's reference was when that pose was due; then, once the
    // path was passed on, the path's, ending at its last waypoint.
    let published = seen["reference"].as_array().unwrap();
    assert_eq!(published.len(), 2, "the scenario's and the path's");
    let scenario_ref = &published[0];
    assert_eq!(scenario_ref["frame"], "odom");
    let mut compared = 0;
    for (stamp, xy) in scenario_ref["stamps_ns"]
        .as_array()
        .unwrap()
        .iter()
        .zip(scenario_ref["xy"].as_array().unwrap())
    {
        let t = (stamp.as_i64().unwrap() as i128 - offset - epoch) as f64 * 1e-9;
        if t >= start_s {
            break;
        }
        if let Some(c) = references
            .iter()
            .find(|c| (c.sample_time_s - t).abs() < 1e-6)
        {
            let d =
                (c.value[0] - xy[0].as_f64().unwrap()).hypot(c.value[1] - xy[1].as_f64().unwrap());
            assert!(
                d < 1e-9,
                "at t = {t} s the published reference is {d} m from the controller's"
            );
            compared += 1;
        }
    }
    assert!(
        compared >= 5,
        "{compared} poses of the scenario's reference compared"
    );
    let path_ref = published[1]["xy"].as_array().unwrap();
    let last_pose = path_ref.last().unwrap();
    assert_eq!(
        [
            last_pose[0].as_f64().unwrap(),
            last_pose[1].as_f64().unwrap()
        ],
        end
    );

    // And the robot follows it: from where it was when the path began, it
    // comes to the path's end (1.2 s after the path's end: 0.015–0.2 m
    // measured, the spread the machine's load gives a real-time run).
    let distance = |e: &StateEstimate| {
        ((e.contact[0] - end[0]).powi(2) + (e.contact[1] - end[1]).powi(2)).sqrt()
    };
    let at_start = estimates
        .iter()
        .find(|e| e.sample_time_s >= start_s)
        .map(distance)
        .unwrap();
    let off = distance(estimates.last().unwrap());
    eprintln!(
        "path from t = {start_s:.3} s: the contact point {at_start:.3} m from the path's end at its start, {off:.3} m at the run's end"
    );
    assert!(
        off < 0.5 * at_start,
        "the contact point went from {at_start} m to {off} m from the path's end"
    );
    assert_eq!(
        rollo_runtime::ipc::leftover_files(&prefix),
        Vec::<std::path::PathBuf>::new()
    );
}
