//! Model-in-the-loop: a control law closing the loop on the plant in one
//! process, and the paper's scenarios (MODEL.md, "The paper's scenarios").
//!
//! Two ways to close the loop:
//! - [`ControlMode::Continuous`]: the law is evaluated at every RK4 stage, as
//!   the paper simulates; a trajectory law's ∫e is integrated with the state.
//! - [`ControlMode::ZeroOrderHold`]: the law is evaluated at the control
//!   instants k/f and its generalized force is held until the next one, with
//!   the plant taking RK4 substeps in between.
//!
//! The plant integrates in angular-velocity coordinates; a trajectory law's
//! τ_t = B_tᵀ g_p is carried into them as τ = T⁻ᵀ τ_t (B_t = B T), which is
//! the same g_p seen through the other coordinates.
//!
//! ```
//! use rollo_model::simulation::{ClosedLoop, ControlMode, Scenario};
//! let scn = Scenario::paper_angular_velocity();
//! let mut sim = ClosedLoop::new(&scn, ControlMode::Continuous).unwrap();
//! let mut last = None;
//! sim.run(0.5, 0.01, |s| last = Some(*s)).unwrap();
//! // ω_d − ω decays as e^{−K_v t} from |e(0)| = |[−2.5, −4, −6]| rad/s.
//! let e0 = 58.25f64.sqrt();
//! let e = last.unwrap().error.norm();
//! assert!((e - e0 * (-10.0f64 * 0.5).exp()).abs() < 1e-6 * e0);
//! ```

use nalgebra::{UnitQuaternion, Vector2, Vector3, Vector6};

use crate::allocation::RotorGeometry;
use crate::allocation::bounded::{Allocator, AllocatorSettings, ContactModel};
use crate::control::{
    AngularVelocityReference, ControlOutput, Gains, Law, LawInput, TrajectoryReference,
};
use crate::dynamics::{Body, ContactForce, Coordinates, Terms};
use crate::geometry::ContactGeometry;
use crate::plant::{DEFAULT_CONCAVITY_MARGIN, Plant, PlantError, PlantState, StageInput};
use crate::terrain::AnalyticTerrain;

/// How the initial motion is given.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum InitialMotion {
    /// ω₀ (rad/s, inertial).
    AngularVelocity(Vector3<f64>),
    /// ṙ_m₀ (m/s) and ψ̇₀ (rad/s).
    ContactVelocity {
        /// [ẋ_C, ẏ_C] (m/s).
        velocity: Vector2<f64>,
        /// ψ̇ (rad/s).
        psi_dot: f64,
    },
}

/// A closed-loop experiment: robot, terrain, law, initial state, duration.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Short name.
    pub name: String,
    /// The robot.
    pub body: Body,
    /// The terrain.
    pub terrain: AnalyticTerrain,
    /// The control law and its reference.
    pub law: Law,
    /// Initial contact point [x_C, y_C] (m).
    pub initial_contact: Vector2<f64>,
    /// Initial orientation.
    pub initial_orientation: UnitQuaternion<f64>,
    /// Initial motion.
    pub initial_motion: InitialMotion,
    /// Simulated duration (s).
    pub duration: f64,
    /// Largest RK4 step (s).
    pub max_step: f64,
    /// Margin of the concavity check.
    pub concavity_margin: f64,
    /// The rotors.
    pub rotors: RotorGeometry,
    /// Ideal or bounded actuators.
    pub actuation: Actuation,
}

impl Scenario {
    /// The paper's angular-velocity experiment (Table I, Fig 3).
    pub fn paper_angular_velocity() -> Self {
        Self {
            name: "paper-angular-velocity".into(),
            body: Body::paper_default(),
            terrain: AnalyticTerrain::paper_crater(),
            law: Law::AngularVelocity {
                kv: Vector3::repeat(10.0),
                reference: AngularVelocityReference::Paper,
            },
            initial_contact: Vector2::new(-0.5, -0.5),
            initial_orientation: UnitQuaternion::identity(),
            initial_motion: InitialMotion::AngularVelocity(Vector3::new(4.5, 3.0, 2.0)),
            duration: 5.0,
            max_step: 1e-4,
            concavity_margin: DEFAULT_CONCAVITY_MARGIN,
            rotors: RotorGeometry::hexacopter_default(),
            actuation: Actuation::Ideal,
        }
    }

    /// The paper's trajectory experiment (Table II, Fig 4).
    pub fn paper_trajectory() -> Self {
        Self {
            name: "paper-trajectory".into(),
            body: Body::paper_default(),
            terrain: AnalyticTerrain::paper_bowl(),
            law: Law::Trajectory {
                gains: Gains {
                    kp: Vector3::new(10.0, 10.0, 0.0),
                    kv: Vector3::new(5.0, 5.0, 0.0),
                    ki: Vector3::zeros(),
                },
                reference: TrajectoryReference::paper_circle(),
            },
            initial_contact: Vector2::new(3.0, 6.0),
            initial_orientation: UnitQuaternion::identity(),
            initial_motion: InitialMotion::ContactVelocity {
                velocity: Vector2::new(0.0, 1.0),
                psi_dot: 0.0,
            },
            duration: 10.0,
            max_step: 1e-4,
            concavity_margin: DEFAULT_CONCAVITY_MARGIN,
            rotors: RotorGeometry::hexacopter_default(),
            actuation: Actuation::Ideal,
        }
    }

    /// A scenario by its name.
    pub fn by_name(name: &str) -> Option<Self> {
        match name {
            "paper-angular-velocity" => Some(Self::paper_angular_velocity()),
            "paper-trajectory" => Some(Self::paper_trajectory()),
            _ => None,
        }
    }

    /// The names [`Scenario::by_name`] knows.
    pub const NAMES: [&'static str; 2] = ["paper-angular-velocity", "paper-trajectory"];

    /// Whether the sphere can roll where the scenario sends it: at the
    /// initial contact point and, for the trajectory law, at every point of
    /// the reference path (sampled every 10 ms over the run, at most 100 001 points) the terrain
    /// must have a jet and touch the sphere at one point (1 − Rκ above the
    /// margin). The error says where and why not.
    pub fn check_rollable(&self) -> Result<(), String> {
        let at = |x: f64, y: f64, what: &str| -> Result<(), String> {
            let jet = crate::terrain::Terrain::jet(&self.terrain, x, y)
                .map_err(|e| format!("{what}: {e}"))?;
            ContactGeometry::new(x, y, &jet, self.body.radius, self.concavity_margin)
                .map(|_| ())
                .map_err(|e| format!("{what}: {e}"))
        };
        let c = self.initial_contact;
        at(c.x, c.y, "the initial contact point")?;
        if let Law::Trajectory { reference, .. } = &self.law {
            // Every 10 ms, or 100 000 points over a longer run.
            let dt = (self.duration / 1e5).max(0.01);
            let n = (self.duration / dt).ceil() as usize;
            for k in 0..=n {
                let t = (k as f64 * dt).min(self.duration);
                let p = crate::control::TrajectoryReference::at(reference, t).theta;
                at(p.x, p.y, &format!("the reference path at t = {t:.2} s"))?;
            }
        }
        Ok(())
    }

    /// The initial plant state (ψ₀ = 0).
    pub fn initial_state(&self) -> Result<PlantState, PlantError> {
        let c = self.initial_contact;
        match self.initial_motion {
            InitialMotion::AngularVelocity(omega) => Ok(PlantState {
                contact: c,
                q: self.initial_orientation,
                omega,
                psi: 0.0,
            }),
            InitialMotion::ContactVelocity { velocity, psi_dot } => {
                let jet = crate::terrain::Terrain::jet(&self.terrain, c.x, c.y)?;
                let geom =
                    ContactGeometry::new(c.x, c.y, &jet, self.body.radius, self.concavity_margin)?;
                Ok(PlantState::from_contact_velocity(
                    &geom,
                    self.initial_orientation,
                    velocity,
                    psi_dot,
                    0.0,
                ))
            }
        }
    }
}

/// How the law closes the loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ControlMode {
    /// Law evaluated inside the integrator.
    Continuous,
    /// Law evaluated at `rate_hz`, generalized force held in between.
    ZeroOrderHold {
        /// Control rate (Hz).
        rate_hz: f64,
    },
}

/// One recorded instant of a closed-loop run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Time (s).
    pub t: f64,
    /// Contact point r_C (m, inertial).
    pub contact: Vector3<f64>,
    /// Centre of the sphere r_P (m, inertial).
    pub centre: Vector3<f64>,
    /// ω (rad/s, inertial).
    pub omega: Vector3<f64>,
    /// ψ (rad).
    pub psi: f64,
    /// The generalized force applied, in the law's coordinates (N·m, or N, N, N·m).
    pub generalized_force: Vector3<f64>,
    /// The tracking error at this instant: ω_d − ω or θ_d − θ_t.
    pub error: Vector3<f64>,
    /// The contact force with ideal rotors realising the held command.
    pub contact_force: ContactForce,
    /// Rotor thrusts (N), ideal minimum-norm allocation.
    pub thrusts: Vector6<f64>,
    /// The larger principal curvature at the contact (1/m).
    pub max_curvature: f64,
    /// τ not produced by the rotors (law coordinates; zero with ideal actuators).
    pub unallocated: Vector3<f64>,
}

/// Why a run stopped.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum SimulationError {
    /// The plant could not go on.
    #[error("at t = {t:.4} s: {source}")]
    Plant {
        /// Time (s).
        t: f64,
        /// Cause.
        source: PlantError,
    },
    /// The rotors cannot realise the command (P Pᵀ singular).
    #[error("at t = {t:.4} s: the rotor geometry cannot realise the generalized force")]
    Allocation {
        /// Time (s).
        t: f64,
    },
    /// Bad run parameters.
    #[error("invalid run parameter: {0}")]
    Parameter(&'static str),
}

#[derive(Debug, Clone, Copy)]
struct Held {
    output: ControlOutput,
    tau_omega: Vector3<f64>,
    thrusts: Vector6<f64>,
    unallocated: Vector3<f64>,
    saturated: bool,
}

/// The actuators of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Actuation {
    /// Unbounded thrusts, minimum norm (the paper's assumption).
    Ideal,
    /// MODEL.md's rotor bounds, with the bounded allocator.
    Bounded(AllocatorSettings),
}

/// (thrusts, τ in ω coordinates, unallocated τ, saturated).
type Realised = (Vector6<f64>, Vector3<f64>, Vector3<f64>, bool);

/// Thrusts for a law's output: (thrusts, τ in ω coordinates actually
/// produced, unallocated τ in the law's coordinates, saturated).
fn realise(
    rotors: &RotorGeometry,
    allocator: Option<&mut Allocator>,
    geom: &ContactGeometry,
    q: &nalgebra::UnitQuaternion<f64>,
    out: &ControlOutput,
) -> Option<Realised> {
    match allocator {
        None => {
            let f = rotors.allocate_ideal(&out.g, q, &out.generalized_force)?;
            let tau_omega = to_angular_velocity_coordinates(geom, out)?;
            Some((f, tau_omega, Vector3::zeros(), false))
        }
        Some(a) => {
            let cm = ContactModel {
                force_without_rotors: out.contact_force_without_rotors,
                normal: out.normal,
            };
            let r = a.solve(&out.g, q, &out.generalized_force, Some(&cm));
            let tau_omega = geom.b().transpose() * rotors.wrench(q, &r.thrusts);
            Some((
                r.thrusts,
                tau_omega,
                r.residual,
                r.saturated(&out.generalized_force),
            ))
        }
    }
}

/// A law in the loop with a plant.
#[derive(Debug, Clone)]
pub struct ClosedLoop {
    /// The plant.
    pub plant: Plant<AnalyticTerrain>,
    /// The law.
    pub law: Law,
    /// The rotors (ideal).
    pub rotors: RotorGeometry,
    /// How the loop is closed.
    pub mode: ControlMode,
    /// ∫e of the trajectory law in zero-order-hold mode (continuous mode keeps it in the plant's aux).
    integral: Vector3<f64>,
    held: Option<Held>,
    allocator: Option<Allocator>,
    /// The last allocation problem posed at a control instant (for benchmarks).
    pub last_problem: Option<AllocationProblem>,
}

/// One allocation problem: G, orientation, τ and the contact model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AllocationProblem {
    /// G (B or B_t), 6×3.
    pub g: nalgebra::Matrix6x3<f64>,
    /// Orientation.
    pub q: nalgebra::UnitQuaternion<f64>,
    /// τ requested.
    pub tau: Vector3<f64>,
    /// The contact model.
    pub contact: ContactModel,
}

/// The generalized force τ = Bᵀ g_p that a law's output implies, in
/// angular-velocity coordinates.
pub fn to_angular_velocity_coordinates(
    geom: &ContactGeometry,
    out: &ControlOutput,
) -> Option<Vector3<f64>> {
    match out.coords {
        Coordinates::AngularVelocity => Some(out.generalized_force),
        Coordinates::ContactPoint => geom
            .omega_from_theta_dot()
            .transpose()
            .lu()
            .solve(&out.generalized_force),
    }
}

impl ClosedLoop {
    /// Sets up the run of `scenario` in `mode`.
    pub fn new(scenario: &Scenario, mode: ControlMode) -> Result<Self, SimulationError> {
        if let ControlMode::ZeroOrderHold { rate_hz } = mode
            && !positive(rate_hz)
        {
            return Err(SimulationError::Parameter("control rate must be positive"));
        }
        if !positive(scenario.max_step) {
            return Err(SimulationError::Parameter("step must be positive"));
        }
        let state = scenario
            .initial_state()
            .map_err(|source| SimulationError::Plant { t: 0.0, source })?;
        let mut plant = Plant::new(
            scenario.body,
            scenario.terrain.clone(),
            state,
            scenario.max_step,
        );
        plant.concavity_margin = scenario.concavity_margin;
        Ok(Self {
            plant,
            law: scenario.law.clone(),
            rotors: scenario.rotors,
            mode,
            integral: Vector3::zeros(),
            held: None,
            allocator: None,
            last_problem: None,
        }
        .with_actuation(scenario.actuation))
    }

    /// Uses `actuation` from now on (default [`Actuation::Ideal`]).
    pub fn with_actuation(mut self, actuation: Actuation) -> Self {
        self.allocator = match actuation {
            Actuation::Ideal => None,
            Actuation::Bounded(settings) => Some(Allocator::new(self.rotors, settings)),
        };
        self
    }

    fn integral_now(&self) -> Vector3<f64> {
        match self.mode {
            ControlMode::Continuous => self.plant.aux,
            ControlMode::ZeroOrderHold { .. } => self.integral,
        }
    }

    /// Evaluates the law at the plant's current state.
    fn command(&mut self, geom: &ContactGeometry, terms: &Terms) -> Result<Held, SimulationError> {
        let t = self.plant.t;
        let s = &self.plant.state;
        let integral = self.integral_now();
        let out = self.law.evaluate_with_terms(
            &self.plant.body,
            &LawInput {
                t,
                geom,
                q: &s.q,
                omega: &s.omega,
                psi: s.psi,
                integral: &integral,
            },
            terms,
        );
        let q = s.q;
        self.last_problem = Some(AllocationProblem {
            g: out.g,
            q,
            tau: out.generalized_force,
            contact: ContactModel {
                force_without_rotors: out.contact_force_without_rotors,
                normal: out.normal,
            },
        });
        let (thrusts, tau_omega, unallocated, saturated) =
            realise(&self.rotors, self.allocator.as_mut(), geom, &q, &out)
                .ok_or(SimulationError::Allocation { t })?;
        Ok(Held {
            output: out,
            tau_omega,
            thrusts,
            unallocated,
            saturated,
        })
    }

    fn sample(&mut self) -> Result<Sample, SimulationError> {
        let t = self.plant.t;
        let (geom, terms) = self
            .plant
            .evaluate(&self.plant.state)
            .map_err(|source| SimulationError::Plant { t, source })?;
        let applied = match (self.mode, self.held) {
            (ControlMode::ZeroOrderHold { .. }, Some(h)) => h,
            _ => self.command(&geom, &terms)?,
        };
        sample_of(
            &self.plant,
            &self.law,
            &self.rotors,
            &applied.thrusts,
            &applied.tau_omega,
            &applied.unallocated,
        )
    }

    /// Runs from the current time to `duration` (s), calling `on_sample` at
    /// every multiple of `sample_interval` (s), t = 0 included.
    pub fn run<F>(
        &mut self,
        duration: f64,
        sample_interval: f64,
        mut on_sample: F,
    ) -> Result<(), SimulationError>
    where
        F: FnMut(&Sample),
    {
        if !positive(sample_interval) {
            return Err(SimulationError::Parameter(
                "sample interval must be positive",
            ));
        }
        let period = match self.mode {
            ControlMode::Continuous => f64::INFINITY,
            ControlMode::ZeroOrderHold { rate_hz } => 1.0 / rate_hz,
        };
        // Events on integer grids, so no clock drifts: control k·period, samples j·interval.
        let eps = 1e-9 * period.min(sample_interval);
        let mut k: u64 = (self.plant.t / period + 0.5).floor() as u64;
        let mut j: u64 = (self.plant.t / sample_interval - eps).ceil().max(0.0) as u64;
        loop {
            let t = self.plant.t;
            if period.is_finite() && t >= k as f64 * period - eps {
                let (geom, terms) = self
                    .plant
                    .evaluate(&self.plant.state)
                    .map_err(|source| SimulationError::Plant { t, source })?;
                let held = self.command(&geom, &terms)?;
                self.held = Some(held);
                k += 1;
            }
            if t >= j as f64 * sample_interval - eps {
                on_sample(&self.sample()?);
                j += 1;
            }
            if t >= duration - eps {
                return Ok(());
            }
            let t_next = (k as f64 * period)
                .min(j as f64 * sample_interval)
                .min(duration);
            self.step_to(t_next)?;
            if period.is_finite() {
                // integral of e over the hold just finished (rectangle rule)
                // No wind-up: the integral is frozen while the rotors saturate.
                if let Some(h) = self.held
                    && !h.saturated
                {
                    self.integral += h.output.integral_rate * (t_next - t);
                }
            }
        }
    }

    fn step_to(&mut self, t_next: f64) -> Result<(), SimulationError> {
        let t0 = self.plant.t;
        let result = match (self.mode, self.held) {
            (ControlMode::ZeroOrderHold { .. }, Some(h)) => {
                let held = StageInput {
                    generalized_force: h.tau_omega,
                    aux_rate: Vector3::zeros(),
                };
                self.plant.advance_to(t_next, |_| Ok(held))
            }
            _ => {
                let law = &self.law;
                let body = self.plant.body;
                let rotors = self.rotors;
                let mut allocator = self.allocator.as_mut();
                self.plant.advance_to(t_next, |stage| {
                    let out = law.evaluate_with_terms(
                        &body,
                        &LawInput {
                            t: stage.t,
                            geom: stage.geom,
                            q: &stage.state.q,
                            omega: &stage.state.omega,
                            psi: stage.state.psi,
                            integral: stage.aux,
                        },
                        stage.terms,
                    );
                    let (_, tau, _, saturated) = realise(
                        &rotors,
                        allocator.as_deref_mut(),
                        stage.geom,
                        &stage.state.q,
                        &out,
                    )
                    .ok_or(PlantError::SingularMass { t: stage.t })?;
                    Ok(StageInput {
                        generalized_force: tau,
                        aux_rate: if saturated {
                            Vector3::zeros()
                        } else {
                            out.integral_rate
                        },
                    })
                })
            }
        };
        result.map_err(|source| SimulationError::Plant { t: t0, source })
    }
}

/// The norm of `e` over the `tracked` axes (see [`Law::tracked_axes`]).
pub fn tracked_norm(e: &Vector3<f64>, tracked: [bool; 3]) -> f64 {
    (0..3)
        .filter(|&i| tracked[i])
        .map(|i| e[i] * e[i])
        .sum::<f64>()
        .sqrt()
}

fn positive(v: f64) -> bool {
    v.is_finite() && v > 0.0
}

/// The record of a plant's current instant under thrusts `thrusts` (N),
/// whose generalized force is `tau_omega` (ω coordinates): the error and the
/// generalized force in `law`'s coordinates (τ = Gᵀ A f), and the contact
/// force those rotors imply.
pub fn sample_of<T: crate::terrain::Terrain>(
    plant: &Plant<T>,
    law: &Law,
    rotors: &RotorGeometry,
    thrusts: &Vector6<f64>,
    tau_omega: &Vector3<f64>,
    unallocated: &Vector3<f64>,
) -> Result<Sample, SimulationError> {
    let t = plant.t;
    let plant_err = |source| SimulationError::Plant { t, source };
    let s = plant.state;
    let (geom, terms) = plant.evaluate(&s).map_err(plant_err)?;
    let out = law.evaluate_with_terms(
        &plant.body,
        &LawInput {
            t,
            geom: &geom,
            q: &s.q,
            omega: &s.omega,
            psi: s.psi,
            integral: &Vector3::zeros(),
        },
        &terms,
    );
    let omega_dot = plant
        .angular_acceleration(&geom, &terms, tau_omega, t)
        .map_err(plant_err)?;
    let red = plant
        .body
        .reduced(&geom, &terms, Coordinates::AngularVelocity, &s.omega);
    let v_dot = red.velocity_rate(&omega_dot);
    let g_p = rotors.wrench(&s.q, thrusts);
    let contact_force = plant.body.contact_force(
        &geom,
        &terms,
        &v_dot.fixed_rows::<3>(0).into(),
        &g_p.fixed_rows::<3>(0).into(),
    );
    Ok(Sample {
        t,
        contact: geom.contact,
        centre: geom.centre(),
        omega: s.omega,
        psi: s.psi,
        generalized_force: out.g.transpose() * g_p,
        error: out.error,
        contact_force,
        thrusts: *thrusts,
        max_curvature: geom.max_curvature,
        unallocated: *unallocated,
    })
}

/// The figures `rollo sim` prints.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Summary {
    /// The axes the error figures cover.
    pub tracked: [bool; 3],
    /// |e| at the last sample.
    pub final_error: f64,
    /// max |e| over the run.
    pub peak_error: f64,
    /// |e(0)|.
    pub initial_error: f64,
    /// First time after which |e| stays within `settle_fraction`·|e(0)| (s); `None` if never.
    pub settle_time: Option<f64>,
    /// The band used for the settle time (fraction of |e(0)|).
    pub settle_fraction: f64,
    /// max |e| after the settle time.
    pub max_error_after_settle: f64,
    /// RMS of |e| over the run.
    pub rms_error: f64,
    /// max |τ| (norm of the generalized force).
    pub peak_generalized_force: f64,
    /// min λ·n (N).
    pub min_normal_force: f64,
    /// max tangential/normal force ratio over the samples in contact: the
    /// friction coefficient needed not to slip.
    pub max_required_friction: f64,
    /// Samples where λ·n ≤ 0: the sphere would leave the ground.
    pub contact_lost_samples: usize,
    /// max rotor thrust with ideal allocation (N).
    pub peak_thrust: f64,
    /// min rotor thrust with ideal allocation (N).
    pub min_thrust: f64,
    /// Time with τ not fully produced (s, from the samples' spacing).
    pub saturated_time: f64,
    /// max |unallocated τ|.
    pub peak_unallocated: f64,
}

impl Summary {
    /// Computes the summary of a run's samples (at least one). The error
    /// figures are norms over the `tracked` axes (see [`Law::tracked_axes`]):
    /// an axis without feedback is not tracked, by design, and its drift is
    /// not a tracking error.
    pub fn of(samples: &[Sample], settle_fraction: f64, tracked: [bool; 3]) -> Option<Self> {
        let first = samples.first()?;
        let last = samples.last()?;
        let norm = |s: &Sample| tracked_norm(&s.error, tracked);
        let e0 = norm(first);
        let band = settle_fraction * e0;
        let mut settle_index = Some(samples.len() - 1);
        for (i, s) in samples.iter().enumerate().rev() {
            if norm(s) > band {
                settle_index = if i + 1 < samples.len() {
                    Some(i + 1)
                } else {
                    None
                };
                break;
            }
            settle_index = Some(i);
        }
        let settle_time = settle_index.map(|i| samples[i].t);
        let max_error_after_settle = settle_index.map_or(f64::NAN, |i| {
            samples[i..].iter().map(norm).fold(0.0, f64::max)
        });
        let fold = |f: &dyn Fn(&Sample) -> f64, init: f64, m: fn(f64, f64) -> f64| {
            samples.iter().map(f).fold(init, m)
        };
        Some(Self {
            tracked,
            final_error: norm(last),
            peak_error: fold(&norm, 0.0, f64::max),
            initial_error: e0,
            settle_time,
            settle_fraction,
            max_error_after_settle,
            rms_error: (samples.iter().map(|s| norm(s).powi(2)).sum::<f64>()
                / samples.len() as f64)
                .sqrt(),
            peak_generalized_force: fold(&|s| s.generalized_force.norm(), 0.0, f64::max),
            min_normal_force: fold(&|s| s.contact_force.normal, f64::INFINITY, f64::min),
            max_required_friction: samples
                .iter()
                .filter(|s| s.contact_force.normal > 0.0)
                .map(|s| s.contact_force.required_friction())
                .fold(0.0, f64::max),
            contact_lost_samples: samples
                .iter()
                .filter(|s| s.contact_force.normal <= 0.0)
                .count(),
            peak_thrust: fold(&|s| s.thrusts.max(), f64::NEG_INFINITY, f64::max),
            min_thrust: fold(&|s| s.thrusts.min(), f64::INFINITY, f64::min),
            saturated_time: {
                let dt = if samples.len() > 1 {
                    (last.t - first.t) / (samples.len() - 1) as f64
                } else {
                    0.0
                };
                samples
                    .iter()
                    .filter(|s| s.unallocated.norm() > 1e-9 * (1.0 + s.generalized_force.norm()))
                    .count() as f64
                    * dt
            },
            peak_unallocated: fold(&|s| s.unallocated.norm(), 0.0, f64::max),
        })
    }
}
