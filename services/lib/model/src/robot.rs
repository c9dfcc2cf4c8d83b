//! The simulated robot the plant process stands in with: the rolling sphere
//! of [`crate::plant`] under its rotors' thrusts held over each step (the
//! zero-order hold of `rollo sim --control-rate`), its sensors (a MEMS IMU
//! every step, pose fixes every `fix_every` steps, with bias and noise), the
//! rotors' failsafe when commands go stale, and the record of the run
//! (every 10 ms, or the whole number of periods just under it). Plain values in and out; the plant process turns them into messages.

use nalgebra::{UnitQuaternion, Vector2, Vector3, Vector6};

use crate::allocation::RotorGeometry;
use crate::allocation::response::{RotorResponse, RotorThrusts};
use crate::control::Law;
use crate::noise::Gaussian;
use crate::plant::{ImuReading, Plant, PlantError};
use crate::simulation::{Sample, SimulationError, sample_of};
use crate::terrain::AnalyticTerrain;

/// The sensors' figures (per sample), and the seed of their noise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorModel {
    /// Gyro white noise, one σ per axis (rad/s).
    pub gyro_noise_std: f64,
    /// Gyro bias (rad/s, body).
    pub gyro_bias: [f64; 3],
    /// Accelerometer white noise, one σ per axis (m/s²).
    pub accel_noise_std: f64,
    /// Accelerometer bias (m/s², body).
    pub accel_bias: [f64; 3],
    /// Pose-fix position noise, one σ per axis (m).
    pub fix_position_std: f64,
    /// Pose-fix orientation noise, one σ per axis (rad).
    pub fix_orientation_std: f64,
    /// A pose fix every this many steps (count).
    pub fix_every: u64,
    /// Seed of the four noise streams.
    pub seed: u64,
}

/// A pose fix: the centre and the orientation, with their noise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fix {
    /// Centre (m, inertial).
    pub position: Vector3<f64>,
    /// Orientation, body → inertial.
    pub orientation: UnitQuaternion<f64>,
}

/// The true state at a sample, with the contact force of the thrusts in force.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Truth {
    /// Contact point (m, inertial).
    pub contact: Vector3<f64>,
    /// Centre (m, inertial).
    pub centre: Vector3<f64>,
    /// Orientation, body → inertial.
    pub q: UnitQuaternion<f64>,
    /// ω (rad/s, inertial).
    pub omega: Vector3<f64>,
    /// Contact-point velocity (m/s, inertial).
    pub contact_velocity: Vector2<f64>,
    /// ψ (rad).
    pub psi: f64,
    /// λ·n (N).
    pub normal_force: f64,
    /// |λ − (λ·n) n| (N).
    pub tangential_force: f64,
}

/// What the robot's sensors give at the current sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Readings {
    /// Sample time (s).
    pub t: f64,
    /// Step of the sample (count).
    pub step: u64,
    /// Measured angular rate (rad/s, body).
    pub gyro: Vector3<f64>,
    /// Measured specific force (m/s², body).
    pub specific_force: Vector3<f64>,
    /// The pose fix, on the steps that have one.
    pub fix: Option<Fix>,
    /// The truth.
    pub truth: Truth,
}

/// One row of the robot's record (every 10 ms): what `rollo sim` records
/// at the sample, and the true pose there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Record {
    /// The sample, in `rollo sim`'s columns (its `t` is the sample time, s).
    pub sample: Sample,
    /// The true pose at it (no contact force: NaN).
    pub truth: Truth,
}

/// The simulated robot: sphere, rotors, sensors, record.
#[derive(Debug, Clone)]
pub struct SimulatedRobot {
    /// The rolling sphere.
    pub plant: Plant<AnalyticTerrain>,
    law: Law,
    rotors: RotorGeometry,
    sensors: SensorModel,
    noise: [Gaussian; 4],
    period: f64,
    steps: u64,
    /// Steps between recorded samples: the whole number of periods in
    /// 10 ms, at least one (at 250 Hz every 2 steps, 8 ms).
    record_every: u64,
    /// The current step (count).
    pub step: u64,
    /// The command (N).
    thrusts: Vector6<f64>,
    /// What the rotors produce of it: their response, per unit gain.
    produced: RotorThrusts,
    /// Each rotor's true thrust per unit of its command (dimensionless).
    gains: Vector6<f64>,
    unallocated: Vector3<f64>,
    tau_omega: Vector3<f64>,
    /// The step whose sample was recorded last.
    recorded_step: Option<u64>,
    /// Commands whose thrusts were not finite (count): taken as zero thrust.
    pub rejected: u64,
    /// μ of the contact, for the slip check.
    pub friction: f64,
    /// Lift-off and slip, checked at every recorded sample.
    pub contact: crate::simulation::ContactLog,
}

impl SimulatedRobot {
    /// A robot stepping `plant` every `period` (s) for `steps` steps.
    pub fn new(
        plant: Plant<AnalyticTerrain>,
        law: Law,
        rotors: RotorGeometry,
        sensors: SensorModel,
        period: f64,
        steps: u64,
    ) -> Self {
        // Not a whole number of periods (4 ms): the record and its contact
        // checks still run, a little more often.
        let record_every = ((0.01 / period + 1e-9).floor() as u64).max(1);
        let seed = sensors.seed;
        let n = |k: u64, std: f64| Gaussian::new(seed.wrapping_add(k), std);
        Self {
            plant,
            law,
            rotors,
            noise: [
                n(0, sensors.gyro_noise_std),
                n(1, sensors.accel_noise_std),
                n(2, sensors.fix_position_std),
                n(3, sensors.fix_orientation_std),
            ],
            sensors,
            period,
            steps,
            record_every,
            step: 0,
            thrusts: Vector6::zeros(),
            produced: RotorThrusts::new(RotorResponse::IDEAL),
            gains: Vector6::repeat(1.0),
            unallocated: Vector3::zeros(),
            tau_omega: Vector3::zeros(),
            recorded_step: None,
            rejected: 0,
            friction: crate::allocation::bounded::AllocatorSettings::default().friction,
            contact: crate::simulation::ContactLog::default(),
        }
    }

    /// The same robot with contact friction `mu` for the slip check.
    pub fn with_friction(mut self, mu: f64) -> Self {
        self.friction = mu;
        self
    }

    /// The same robot whose rotors answer their commands through
    /// `response`, each producing `gains[i]` times its command (the truth;
    /// the controller's model may differ).
    pub fn with_rotors(mut self, response: RotorResponse, gains: [f64; 6]) -> Self {
        self.produced = RotorThrusts::new(response);
        self.gains = Vector6::from(gains);
        self
    }

    /// The thrusts the rotors produce now (N).
    pub fn produced_thrusts(&self) -> Vector6<f64> {
        self.gains.component_mul(&self.produced.at(self.plant.t))
    }

    /// Whether the rotors are their commands (no lag, unit gains): the
    /// generalized force is then held over a step to the bit.
    fn ideal_rotors(&self) -> bool {
        self.produced.response.is_ideal() && self.gains == Vector6::repeat(1.0)
    }

    /// True once every step of the run was taken.
    pub fn done(&self) -> bool {
        self.step >= self.steps
    }

    /// The rotors' command: thrusts (N) and the τ they leave unproduced.
    /// Non-finite thrusts are refused (counted; the rotors get zero thrust);
    /// a non-finite unallocated τ is taken as zero.
    pub fn command(&mut self, thrust: &[f64; 6], unallocated: &[f64; 3]) {
        if thrust.iter().all(|v| v.is_finite()) {
            self.thrusts = Vector6::from(*thrust);
            self.unallocated = if unallocated.iter().all(|v| v.is_finite()) {
                Vector3::from(*unallocated)
            } else {
                Vector3::zeros()
            };
        } else {
            self.rejected += 1;
            self.thrusts = Vector6::zeros();
        }
        self.produced.set(self.plant.t, self.thrusts);
    }

    /// The ESCs' failsafe: every rotor at its lower bound.
    pub fn failsafe(&mut self) {
        self.thrusts = Vector6::repeat(self.rotors.thrust_min);
        self.unallocated = Vector3::zeros();
        self.produced.set(self.plant.t, self.thrusts);
    }

    /// The sensors and the truth at the current sample, under the
    /// generalized force in force now.
    pub fn sense(&mut self) -> Result<Readings, PlantError> {
        let s = self.plant.state;
        let produced = self.produced_thrusts();
        if !self.ideal_rotors() {
            // The force in force now: the rotors' thrust changes within a step.
            let (geom, _) = self.plant.evaluate(&s)?;
            self.tau_omega = geom.b().transpose() * self.rotors.wrench(&s.q, &produced);
        }
        let ImuReading {
            gyro,
            specific_force,
            accel,
            geometry: geom,
            terms,
        } = self.plant.ideal_imu(&self.tau_omega)?;
        let c = &self.sensors;
        let [gn, an, pn, rn] = &mut self.noise;
        let gyro_m = Vector3::from_fn(|i, _| gyro[i] + c.gyro_bias[i] + gn.sample());
        let accel_m = Vector3::from_fn(|i, _| specific_force[i] + c.accel_bias[i] + an.sample());
        let centre = geom.centre();
        let fix = self.step.is_multiple_of(c.fix_every).then(|| {
            let position = Vector3::from_fn(|i, _| centre[i] + pn.sample());
            let dq = UnitQuaternion::from_scaled_axis(Vector3::from_fn(|_, _| rn.sample()));
            Fix {
                position,
                orientation: dq * s.q,
            }
        });
        let contact_force = self.plant.body.contact_force(
            &geom,
            &terms,
            &accel,
            &self
                .rotors
                .wrench(&s.q, &produced)
                .fixed_rows::<3>(0)
                .into(),
        );
        Ok(Readings {
            t: self.plant.t,
            step: self.step,
            gyro: gyro_m,
            specific_force: accel_m,
            fix,
            truth: Truth {
                contact: geom.contact,
                centre,
                q: s.q,
                omega: s.omega,
                contact_velocity: terms.contact_velocity,
                psi: s.psi,
                normal_force: contact_force.normal,
                tangential_force: contact_force.tangential,
            },
        })
    }

    /// Whether the current sample is one the record keeps.
    pub fn records_now(&self) -> bool {
        self.step.is_multiple_of(self.record_every)
    }

    /// Whether the current sample is one the record keeps and has not been
    /// taken yet (the last sample of a run, until its step is called).
    pub fn record_pending(&self) -> bool {
        self.records_now() && self.recorded_step != Some(self.step)
    }

    /// The step from the current sample under the thrusts in force: their
    /// generalized force is held over the step; the sample is recorded
    /// first when it is one the record keeps, and returned: the caller
    /// keeps the record (the robot's memory does not grow with the run).
    /// After the last step only the record is taken.
    pub fn step(&mut self) -> Result<Option<Record>, SimulationError> {
        let t = self.plant.t;
        let plant_err = |source| SimulationError::Plant { t, source };
        let s = self.plant.state;
        let (geom, _) = self.plant.evaluate(&s).map_err(plant_err)?;
        let produced = self.produced_thrusts();
        let g = self.rotors.wrench(&s.q, &produced);
        self.tau_omega = geom.b().transpose() * g;
        let mut record = None;
        if self.records_now() {
            let mut sample = sample_of(
                &self.plant,
                &self.law,
                &self.rotors,
                &produced,
                &self.tau_omega,
                &self.unallocated,
            )?;
            sample.events = self
                .contact
                .record(sample.t, &sample.contact_force, self.friction);
            self.recorded_step = Some(self.step);
            record = Some(Record {
                sample,
                truth: Truth {
                    contact: geom.contact,
                    centre: geom.centre(),
                    q: s.q,
                    omega: s.omega,
                    contact_velocity: geom.contact_velocity(&s.omega),
                    psi: s.psi,
                    normal_force: f64::NAN,
                    tangential_force: f64::NAN,
                },
            });
        }
        if self.step < self.steps {
            let t_next = (self.step + 1) as f64 * self.period;
            if self.ideal_rotors() {
                self.plant
                    .advance_held_to(t_next, &self.tau_omega)
                    .map_err(plant_err)?;
            } else {
                // The thrusts follow their response within the step; the
                // directions are held like the ideal rotors' force.
                let (b_t, q) = (geom.b().transpose(), s.q);
                let (rotors, produced, gains) = (self.rotors, self.produced, self.gains);
                self.plant
                    .advance_to(t_next, |stage| {
                        let f = gains.component_mul(&produced.at(stage.t));
                        Ok(crate::plant::StageInput {
                            generalized_force: b_t * rotors.wrench(&q, &f),
                            aux_rate: Vector3::zeros(),
                        })
                    })
                    .map_err(plant_err)?;
            }
            self.step += 1;
        }
        Ok(record)
    }
}

/// The rotors' staleness rule: without a fresh command for `stale_ns`, the
/// ESCs fall to their failsafe. Nothing is stale before the first command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CommandWatchdog {
    /// The bound (ns).
    pub stale_ns: u64,
    last_ns: u64,
}

impl CommandWatchdog {
    /// A watchdog with bound `stale_ns`.
    pub fn new(stale_ns: u64) -> Self {
        Self {
            stale_ns,
            last_ns: 0,
        }
    }

    /// A command arrived at `now_ns`.
    pub fn fed(&mut self, now_ns: u64) {
        self.last_ns = now_ns;
    }

    /// Whether the commands are stale at `now_ns`.
    pub fn stale(&self, now_ns: u64) -> bool {
        self.last_ns > 0 && now_ns.saturating_sub(self.last_ns) > self.stale_ns
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::simulation::Scenario;

    fn robot(sensors: SensorModel) -> SimulatedRobot {
        robot_at(sensors, 1e-3)
    }

    /// The paper's trajectory robot stepping every `period` (s), 50 steps.
    fn robot_at(sensors: SensorModel, period: f64) -> SimulatedRobot {
        let scn = Scenario::paper_trajectory();
        let plant = Plant::new(
            scn.body,
            scn.terrain.clone(),
            scn.initial_state().unwrap(),
            1e-4,
        );
        SimulatedRobot::new(plant, scn.law.clone(), scn.rotors, sensors, period, 50)
    }

    const IDEAL: SensorModel = SensorModel {
        gyro_noise_std: 0.0,
        gyro_bias: [0.0; 3],
        accel_noise_std: 0.0,
        accel_bias: [0.0; 3],
        fix_position_std: 0.0,
        fix_orientation_std: 0.0,
        fix_every: 20,
        seed: 1,
    };

    #[test]
    fn steps_hold_the_thrusts_generalized_force_like_the_plant_itself() {
        let mut r = robot(IDEAL);
        let mut twin = r.plant.clone();
        let thrust = [1.0, 2.0, 0.5, 1.5, 3.0, 0.2];
        r.command(&thrust, &[0.0; 3]);
        let mut records = Vec::new();
        for k in 0..10u64 {
            let s = twin.state;
            let (geom, _) = twin.evaluate(&s).unwrap();
            let tau = geom.b().transpose() * r.rotors.wrench(&s.q, &Vector6::from(thrust));
            let t_next = (k + 1) as f64 * 1e-3;
            twin.advance_held_to(t_next, &tau).unwrap();
            records.extend(r.step().unwrap());
        }
        assert_eq!(r.plant.state, twin.state);
        assert_eq!(r.step, 10);
        // 10 steps: the record holds the sample at 0; the one at 10 ms is
        // taken by the next step.
        assert_eq!(records.len(), 1);
        assert!(r.record_pending());
        assert!(r.step().unwrap().is_some());
        assert!(!r.record_pending());
    }

    /// At 250 Hz (4 ms, which does not divide 10 ms) the record, and the
    /// lift-off and slip checks with it, run every 2 steps (8 ms): they
    /// were silent there.
    #[test]
    fn a_period_that_does_not_divide_10_ms_is_still_recorded() {
        let mut r = robot_at(IDEAL, 4e-3);
        r.command(&[1.0; 6], &[0.0; 3]);
        let mut t = Vec::new();
        for _ in 0..10 {
            t.extend(r.step().unwrap().map(|x| x.sample.t));
        }
        assert_eq!(t.len(), 5, "{t:?}");
        for (k, t) in t.iter().enumerate() {
            assert!((t - k as f64 * 8e-3).abs() < 1e-12, "{t}");
        }
        assert_eq!(r.contact.checks, 5);
    }

    #[test]
    fn ideal_sensors_read_the_truth_and_fixes_come_every_n_steps() {
        let mut r = robot(IDEAL);
        let mut fixes = 0;
        for k in 0..41u64 {
            let x = r.sense().unwrap();
            let ideal = r.plant.ideal_imu(&Vector3::zeros()).unwrap();
            if k == 0 {
                assert_eq!(x.gyro, ideal.gyro);
                assert_eq!(x.specific_force, ideal.specific_force);
            }
            if let Some(f) = x.fix {
                fixes += 1;
                assert_eq!(f.position, x.truth.centre);
                assert_eq!(f.orientation, x.truth.q);
            }
            r.step().unwrap();
        }
        assert_eq!(fixes, 3, "steps 0, 20 and 40");
    }

    #[test]
    fn bias_and_noise_are_the_models() {
        let mems = SensorModel {
            gyro_noise_std: 0.01,
            gyro_bias: [0.1, -0.2, 0.3],
            ..IDEAL
        };
        let mut r = robot(mems);
        let ideal = r.plant.ideal_imu(&Vector3::zeros()).unwrap();
        let n = 2000;
        let mut mean = Vector3::zeros();
        let mut var = 0.0;
        for _ in 0..n {
            let e = r.sense().unwrap().gyro - ideal.gyro;
            mean += e / n as f64;
            var += (e - Vector3::from(mems.gyro_bias)).norm_squared() / (3 * n) as f64;
        }
        assert!(
            (mean - Vector3::from(mems.gyro_bias)).norm() < 4.0 * 0.01 / (n as f64).sqrt() * 3.0
        );
        assert!((var.sqrt() - 0.01).abs() < 0.001, "σ {}", var.sqrt());
    }

    #[test]
    fn non_finite_thrusts_are_refused_and_the_failsafe_is_the_lower_bound() {
        let mut r = robot(IDEAL);
        r.command(&[1.0, f64::NAN, 1.0, 1.0, 1.0, 1.0], &[0.0; 3]);
        assert_eq!(r.rejected, 1);
        assert_eq!(r.thrusts, Vector6::zeros());
        r.command(&[1.0; 6], &[f64::INFINITY, 0.0, 0.0]);
        assert_eq!(
            (r.thrusts, r.unallocated),
            (Vector6::repeat(1.0), Vector3::zeros())
        );
        r.failsafe();
        assert_eq!(r.thrusts, Vector6::repeat(r.rotors.thrust_min));
    }

    /// An ESC and motor's 30 ms lag, without a rate limit.
    const LAG_30_MS: RotorResponse = RotorResponse {
        time_constant_s: 0.03,
        rate_limit_n_per_s: f64::INFINITY,
    };

    /// A 30 ms lag: the thrust recorded after a step of the command is
    /// 1 − e^{−t/T} of it; a rotor with gain 1.1 gives 10 % more; the
    /// ideal rotors with unit gains are the command itself.
    #[test]
    fn lagging_rotors_answer_a_step_as_their_response_says() {
        let gains = [1.1, 1.0, 1.0, 1.0, 1.0, 1.0];
        let mut r = robot(IDEAL).with_rotors(LAG_30_MS, gains);
        let u = [2.0; 6];
        let mut samples = Vec::new();
        for _ in 0..21 {
            r.command(&u, &[0.0; 3]);
            samples.extend(r.step().unwrap().map(|x| x.sample));
        }
        // Recorded at 0, 10 and 20 ms.
        assert_eq!(samples.len(), 3);
        for (k, s) in samples.iter().enumerate() {
            let want = 2.0 * (1.0 - (-s.t / 0.03).exp());
            assert!((s.t - k as f64 * 0.01).abs() < 1e-12);
            assert!(
                (s.thrusts[1] - want).abs() < 1e-12,
                "{} at {}",
                s.thrusts[1],
                s.t
            );
            assert!((s.thrusts[0] - 1.1 * want).abs() < 1e-12);
        }
        assert!((r.produced_thrusts()[1] - 2.0 * (1.0 - (-0.021f64 / 0.03).exp())).abs() < 1e-12);
        let mut ideal = robot(IDEAL).with_rotors(RotorResponse::IDEAL, [1.0; 6]);
        ideal.command(&u, &[0.0; 3]);
        assert_eq!(ideal.produced_thrusts(), Vector6::from(u));
    }

    /// The plant under lagging rotors moves less in the first steps than
    /// under the ideal ones (the thrust is not there yet), and the same as
    /// ideal rotors commanded what the lagging ones produce on average.
    #[test]
    fn a_lagging_rotor_s_force_is_its_mean_thrust_over_the_step() {
        let u = [3.0, 0.5, 3.0, 0.5, 3.0, 0.5];
        let mut lagging = robot(IDEAL).with_rotors(LAG_30_MS, [1.0; 6]);
        let mut averaged = robot(IDEAL);
        lagging.command(&u, &[0.0; 3]);
        let mean = lagging.produced.mean_over(0.0, 1e-3);
        averaged.command(&mean.into(), &[0.0; 3]);
        lagging.step().unwrap();
        averaged.step().unwrap();
        let mut ideal = robot(IDEAL);
        ideal.command(&u, &[0.0; 3]);
        ideal.step().unwrap();
        let mut free = robot(IDEAL);
        free.step().unwrap();
        // What the thrusts did: ~1/60 of the ideal rotors' in the first ms.
        let moved = |r: &SimulatedRobot| (r.plant.state.omega - free.plant.state.omega).norm();
        let ratio = moved(&lagging) / moved(&ideal);
        assert!((0.01..0.025).contains(&ratio), "{ratio}");
        // The force is linear in the thrusts over a step whose directions
        // are held: to first order the mean thrust moves the plant alike
        // (what differs is the state's own change under a force that
        // grows within the step, second order in the step).
        let d = (lagging.plant.state.omega - averaged.plant.state.omega).norm();
        assert!(d < 1e-4 * moved(&lagging), "{d:e} of {:e}", moved(&lagging));
    }

    #[test]
    fn commands_go_stale_only_after_the_bound_and_only_once_fed() {
        let mut w = CommandWatchdog::new(20_000_000);
        assert!(
            !w.stale(1_000_000_000),
            "nothing is stale before the first command"
        );
        w.fed(1_000_000_000);
        assert!(!w.stale(1_020_000_000));
        assert!(w.stale(1_020_000_001));
        w.fed(1_030_000_000);
        assert!(!w.stale(1_040_000_000));
    }
}
