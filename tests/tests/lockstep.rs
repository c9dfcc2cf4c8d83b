//! The process set in lockstep against the single-process simulation
//! (`rollo sim`): the real processes, spawned by the real launcher, each
//! under its own iceoryx2 prefix, step for step the same trajectory.

mod common;
use common::run::{COMPARABLE, max_position_difference, prefix, rows, shared, shm_entries};
use common::{ok, rollo};

fn lockstep_matches_sim(scenario: &str, events: &str) {
    let _cores = shared();
    let dir = tempfile::tempdir().unwrap();
    let set_out = dir.path().join("set");
    let sim_out = dir.path().join("sim");
    let p = prefix(&format!("{}{events}", scenario.replace('-', "")));
    let kind = format!("events=\"{events}\"");
    ok(&rollo(&[
        "up",
        "--lockstep",
        COMPARABLE[0],
        COMPARABLE[1],
        COMPARABLE[2],
        "--scenario",
        scenario,
        "--prefix",
        &p,
        "--set",
        "plant.fix_rate_hz=1000",
        "--set",
        &kind,
        "--out",
        set_out.to_str().unwrap(),
    ]));
    ok(&rollo(&[
        "sim",
        "--scenario",
        scenario,
        "--control-rate",
        "1000",
        "--out",
        sim_out.to_str().unwrap(),
    ]));
    let d = max_position_difference(
        &set_out.join("trajectory.csv"),
        &sim_out.join("trajectory.csv"),
    );
    assert!(
        d < 1e-9,
        "{scenario}: process set and sim differ by {d:e} m"
    );
    assert!(
        shm_entries(&p).is_empty(),
        "left behind: {:?}",
        shm_entries(&p)
    );
}

/// (a) Lockstep with ideal sensors reproduces `rollo sim --control-rate
/// 1000`: the same trajectory to 1e-9 m (with a pose fix every step and the
/// complementary estimator, so the estimate is the true state to rounding).
#[test]
fn lockstep_reproduces_the_single_process_simulation_trajectory() {
    lockstep_matches_sim("paper-trajectory", "socket");
}

/// (a) with `events = "semaphore"`: the chain woken by semaphores runs the
/// same computations in the same order — bit-equal to the simulation too.
#[test]
fn lockstep_with_semaphore_events_reproduces_the_simulation() {
    lockstep_matches_sim("paper-trajectory", "semaphore");
}

/// (a), the angular-velocity scenario.
#[test]
fn lockstep_reproduces_the_single_process_simulation_angular_velocity() {
    lockstep_matches_sim("paper-angular-velocity", "socket");
}

/// A lockstep set and `rollo sim --control-rate 1000` on the paper's
/// trajectory with the scenario parameters `params` (`--param` pairs) for
/// 2 s: asserts their trajectories agree to 1e-9 m and returns the set's
/// `trajectory.csv` rows.
fn lockstep_equals_sim_with(name: &str, params: &[&str]) -> Vec<Vec<f64>> {
    let _cores = shared();
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("set"), dir.path().join("sim"));
    let p = prefix(name);
    let mut with = vec!["--duration", "2"];
    for kv in params {
        with.extend(["--param", kv]);
    }
    let mut up = vec!["up", "--lockstep"];
    up.extend(COMPARABLE);
    up.extend(&with);
    up.extend(["--prefix", &p, "--set", "plant.fix_rate_hz=1000", "--out"]);
    up.push(a.to_str().unwrap());
    ok(&rollo(&up));
    let mut sim = vec!["sim", "--control-rate", "1000"];
    sim.extend(&with);
    sim.extend(["--out", b.to_str().unwrap()]);
    ok(&rollo(&sim));
    let d = max_position_difference(&a.join("trajectory.csv"), &b.join("trajectory.csv"));
    assert!(d < 1e-9, "{name}: differ by {d:e} m");
    rows(&a.join("trajectory.csv"))
}

/// With MODEL.md's thrust limits the process set's allocator and the
/// simulation's solve the same problems in the same order from the same warm
/// start: the trajectories agree to 1e-9 m as well.
#[test]
fn lockstep_with_bounded_rotors_reproduces_the_simulation() {
    let rows = lockstep_equals_sim_with("bounded", &["actuators=\"bounded\""]);
    // and the rotors really were bounded
    let thrusts: Vec<f64> = rows.iter().flat_map(|r| r[19..25].to_vec()).collect();
    assert!(thrusts.iter().all(|f| (0.0..=6.0).contains(f)));
    assert!(
        thrusts.contains(&6.0),
        "the paper's trajectory saturates the rotors"
    );
}

/// Rotors that are not their commands — a 30 ms lag, a 20 N/s rate limit
/// and one rotor 10 % strong — are the same plant in the set's and in the
/// simulation's loop: the thrusts follow their response inside each step
/// in both, the allocators lead the lag alike (each from its own model of
/// the rotors, at the sample's time), and the trajectories still agree to
/// 1e-9 m.
#[test]
fn lockstep_with_lagging_rotors_reproduces_the_simulation() {
    let rows = lockstep_equals_sim_with(
        "lagging",
        &[
            "actuators=\"bounded\"",
            "rotor_time_constant_s=0.03",
            "rotor_lead_s=0.005",
            "plant.rotor_rate_limit_n_per_s=20",
            "plant.rotor_gains=[1.1, 1, 1, 1, 1, 1]",
        ],
    );
    // The recorded thrusts are the produced ones: the first command's,
    // 10 ms after it, rate-limited from rest (at most 20 N/s · 10 ms, and
    // 10 % more on rotor 0).
    let at_10ms = &rows[1];
    assert!((at_10ms[0] - 0.01).abs() < 1e-12, "{}", at_10ms[0]);
    for (i, f) in at_10ms[19..25].iter().enumerate() {
        let most = 0.2 * if i == 0 { 1.1 } else { 1.0 };
        assert!(*f <= most + 1e-12, "rotor {i}: {f} N after 10 ms");
    }
}

/// With the default 50 Hz pose fixes the estimator dead-reckons between
/// fixes; the closed loop then stays within 1e-5 m of the simulation.
#[test]
fn lockstep_with_sparse_fixes_stays_close_to_the_simulation() {
    let _cores = shared();
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("set"), dir.path().join("sim"));
    let p = prefix("sparse");
    ok(&rollo(&[
        "up",
        "--lockstep",
        COMPARABLE[0],
        COMPARABLE[1],
        COMPARABLE[2],
        "--duration",
        "3",
        "--prefix",
        &p,
        "--out",
        a.to_str().unwrap(),
    ]));
    ok(&rollo(&[
        "sim",
        "--control-rate",
        "1000",
        "--duration",
        "3",
        "--out",
        b.to_str().unwrap(),
    ]));
    let d = max_position_difference(&a.join("trajectory.csv"), &b.join("trajectory.csv"));
    assert!(d < 1e-5, "differ by {d:e} m");
    assert!(d > 0.0, "dead reckoning between fixes cannot be exact");
}

/// The governed robot scenario (real rotors, contact first, the governor in
/// the controller process): the set and `rollo sim` agree to 1e-8 m while
/// the rotors have room, and both keep the circle, the contact and the
/// spin. They part later, by design of the physics, not of the code: the
/// estimate equals the truth to rounding (1e-16 m), and a saturated
/// contact-first allocation, whose active constraints switch with the
/// rolling shell's orientation, amplifies that (1e-9 m at 1.4 s, 1e-4 m at
/// 1.8 s); the motion-first paper runs above stay within 1e-9 m.
#[test]
fn lockstep_runs_the_governor_as_the_simulation_does() {
    let _cores = shared();
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("set"), dir.path().join("sim"));
    let p = prefix("governed");
    ok(&rollo(&[
        "up",
        "--lockstep",
        "--scenario",
        "robot-trajectory",
        COMPARABLE[0],
        COMPARABLE[1],
        COMPARABLE[2],
        "--duration",
        "10",
        "--prefix",
        &p,
        "--set",
        "plant.fix_rate_hz=1000",
        "--out",
        a.to_str().unwrap(),
    ]));
    ok(&rollo(&[
        "sim",
        "--scenario",
        "robot-trajectory",
        "--duration",
        "10",
        "--out",
        b.to_str().unwrap(),
    ]));
    let (ra, rb) = (
        rows(&a.join("trajectory.csv")),
        rows(&b.join("trajectory.csv")),
    );
    assert_eq!(ra.len(), rb.len());
    let early = ra
        .iter()
        .zip(&rb)
        .take_while(|(x, _)| x[0] <= 1.2 + 1e-9)
        .map(|(x, y)| (1..7).map(|i| (x[i] - y[i]).abs()).fold(0.0, f64::max))
        .fold(0.0, f64::max);
    assert!(
        early < 1e-8,
        "the set and the simulation differ by {early:e} m before 1.2 s"
    );
    // Both keep the path (after the governor's transition), the contact and ψ.
    let set: serde_json::Value = common::run::report(&a);
    let sim: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(b.join("summary.json")).unwrap()).unwrap();
    for (who, g) in [("set", &set["path"]), ("sim", &sim["governor"])] {
        let rms = g["path_error_rms_m"].as_f64().unwrap();
        let max = g["path_error_max_m"].as_f64().unwrap();
        let rate = g["path_rate_mean"].as_f64().unwrap();
        assert!(
            rms < 0.03 && max < 0.08 && rate > 0.75,
            "{who}: path error rms {rms} max {max} m, rate {rate}"
        );
    }
    assert_eq!(set["contact"]["lift_off_samples"], 0);
    assert_eq!(set["contact"]["checks"], 1001);
    assert_eq!(sim["contact"]["lift_off_instants"], 0);
    let psi = set["contact"]["psi_final_rad"].as_f64().unwrap();
    assert!(psi.abs() < 0.2, "psi at the end {psi} rad");
    assert!(shm_entries(&p).is_empty());
}
