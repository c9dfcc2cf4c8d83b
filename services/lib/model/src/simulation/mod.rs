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

use nalgebra::{Matrix3x6, UnitQuaternion, Vector2, Vector3, Vector6};

use crate::allocation::RotorGeometry;
use crate::allocation::bounded::{Allocator, AllocatorSettings, ContactModel};
use crate::allocation::response::{RotorResponse, RotorThrusts};
use crate::control::{
    AngularVelocityReference, ControlOutput, Gains, Law, LawInput, TrajectoryReference,
};
use crate::dynamics::{Body, ContactForce, Coordinates, Terms};
use crate::geometry::ContactGeometry;
use crate::governor::{Governor, GovernorSettings, Measured};
use crate::identification::{Follower, IdentificationSettings, Identifier};
use crate::plant::{DEFAULT_CONCAVITY_MARGIN, Plant, PlantError, PlantState, StageInput};
use crate::terrain::AnalyticTerrain;

mod contact;
mod identify;
pub use identify::Identified;
use identify::identification;
mod sample;
mod scenario;
mod summary;

pub use contact::{ContactLog, contact_events};
pub use sample::{Sample, sample_of};
pub use scenario::{
    Actuation, ContactLossPolicy, InitialMotion, PlantRotors, ROBOT_NORMAL_FORCE_MARGIN,
    ROBOT_ROTOR_LEAD_S, Scenario,
};
pub use summary::{Summary, saturated_time, tracked_norm};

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
    /// The contact force says the sphere leaves the ground (policy `Stop`).
    #[error(
        "at t = {t:.4} s: the sphere would leave the ground at ({x:.4}, {y:.4}) m: normal force {normal:.4} N < 0; the plant cannot keep it on the surface"
    )]
    ContactLost {
        /// Time (s).
        t: f64,
        /// Contact x (m).
        x: f64,
        /// Contact y (m).
        y: f64,
        /// λ·n (N).
        normal: f64,
    },
}

#[derive(Debug, Clone, Copy)]
struct Held {
    output: ControlOutput,
    tau_omega: Vector3<f64>,
    thrusts: Vector6<f64>,
    unallocated: Vector3<f64>,
    saturated: bool,
    /// Bᵀ and q at the command instant: the thrusts' directions held over
    /// the hold, as the ideal rotors' generalized force is.
    b_t: Matrix3x6<f64>,
    q: UnitQuaternion<f64>,
}

/// (thrusts, τ in ω coordinates, unallocated τ, saturated).
type Realised = (Vector6<f64>, Vector3<f64>, Vector3<f64>, bool);

/// Thrusts for a law's output: (thrusts, τ in ω coordinates actually
/// produced, unallocated τ in the law's coordinates, saturated).
fn realise(
    t: f64,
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
                force_per_generalized_force: out.contact_force_per_generalized_force,
            };
            let r = a.solve_at(t, &out.g, q, &out.generalized_force, Some(&cm));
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
    /// The controller's model of the body (the plant's own may differ).
    pub model: Body,
    /// The reference governor, if the scenario has one.
    pub governor: Option<Governor>,
    /// μ of the contact, for the slip check.
    friction: f64,
    on_contact_loss: ContactLossPolicy,
    /// The contact checked at every control instant.
    pub contact: ContactLog,
    /// The governor's cost per control cycle (ns), for benchmarks.
    pub governor_ns: Vec<u32>,
    /// What the plant's rotors produce of the commands (their true response).
    produced: RotorThrusts,
    /// Each rotor's true thrust per unit of its command (dimensionless).
    gains: Vector6<f64>,
    /// The rotors' nominal response, the allocator's.
    rotor_response: RotorResponse,
    /// The online identification, if the scenario has one, and the
    /// model it scales.
    identification: Option<identify::Identification>,
    /// The mean thrusts the rotors were asked for over the period since
    /// the last control instant (N), as the allocator's model has them.
    thrusts_since: Vector6<f64>,
    /// The identified parameters at each control instant's 10 ms mark.
    pub identified: Vec<Identified>,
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
        let true_rotors = scenario.true_rotors();
        true_rotors
            .response
            .check()
            .map_err(SimulationError::Parameter)?;
        let ideal_rotors = true_rotors.response.is_ideal() && true_rotors.gains == [1.0; 6];
        if mode == ControlMode::Continuous && !ideal_rotors {
            return Err(SimulationError::Parameter(
                "rotors with a response or gains of their own follow held commands: give a control rate",
            ));
        }
        let mut plant = Plant::new(
            scenario.true_body(),
            scenario.terrain.clone(),
            state,
            scenario.max_step,
        );
        plant.concavity_margin = scenario.concavity_margin;
        if scenario.identification.is_some() && mode == ControlMode::Continuous {
            return Err(SimulationError::Parameter(
                "the identification runs at control instants: give a control rate",
            ));
        }
        let governor = match (scenario.governor, mode) {
            (None, _) => None,
            (Some(_), ControlMode::Continuous) => {
                return Err(SimulationError::Parameter(
                    "the governor runs at control instants: give a control rate",
                ));
            }
            (Some(settings), _) => {
                settings
                    .check()
                    .map_err(|_| SimulationError::Parameter("a governor setting is not valid"))?;
                let mut g = Governor::new(&scenario.law, scenario.body, settings);
                g.prepare(
                    &mut scenario.terrain.clone(),
                    scenario.concavity_margin,
                    scenario.duration,
                );
                Some(g)
            }
        };
        Ok(Self {
            model: scenario.body,
            governor,
            friction: scenario.friction,
            on_contact_loss: scenario.on_contact_loss,
            contact: ContactLog::default(),
            governor_ns: Vec::new(),
            plant,
            law: scenario.law.clone(),
            rotors: scenario.rotors,
            mode,
            integral: Vector3::zeros(),
            held: None,
            allocator: None,
            last_problem: None,
            produced: RotorThrusts::new(true_rotors.response),
            gains: Vector6::from(true_rotors.gains),
            rotor_response: scenario.rotor_response,
            identification: identification(scenario, mode),
            thrusts_since: Vector6::zeros(),
            identified: Vec::new(),
        }
        .with_actuation(scenario.actuation))
    }

    /// Uses `actuation` from now on (default [`Actuation::Ideal`]).
    pub fn with_actuation(mut self, actuation: Actuation) -> Self {
        self.allocator = match actuation {
            Actuation::Ideal => None,
            Actuation::Bounded(settings) => {
                Some(Allocator::new(self.rotors, settings).with_response(self.rotor_response))
            }
        };
        self
    }

    fn integral_now(&self) -> Vector3<f64> {
        match self.mode {
            ControlMode::Continuous => self.plant.aux,
            ControlMode::ZeroOrderHold { .. } => self.integral,
        }
    }

    /// Evaluates the law at the plant's current state, with the
    /// controller's model of the body, toward the governed target if there
    /// is a governor (advancing it: call once per control instant).
    fn command(&mut self, geom: &ContactGeometry, terms: &Terms) -> Result<Held, SimulationError> {
        let t = self.plant.t;
        let s = self.plant.state;
        self.identify(t, geom);
        let integral = self.integral_now();
        let model_terms;
        let terms = if self.model == self.plant.body {
            terms
        } else {
            model_terms = self.model.terms(geom, &s.q, &s.omega);
            &model_terms
        };
        let target = match self.governor.as_mut() {
            Some(g) => {
                let t0 = std::time::Instant::now();
                let v = terms.contact_velocity;
                let target = g.step(
                    t,
                    &Measured {
                        theta: Vector3::new(geom.contact.x, geom.contact.y, s.psi),
                        theta_dot: Vector3::new(v.x, v.y, geom.n.dot(&s.omega)),
                        omega: s.omega,
                    },
                );
                self.governor_ns
                    .push(t0.elapsed().as_nanos().min(u32::MAX as u128) as u32);
                target
            }
            None => self.law.target_at(t),
        };
        let out = self.law.evaluate_target(
            &self.model,
            &LawInput {
                t,
                geom,
                q: &s.q,
                omega: &s.omega,
                psi: s.psi,
                integral: &integral,
            },
            terms,
            &target,
        );
        let q = s.q;
        self.last_problem = Some(AllocationProblem {
            g: out.g,
            q,
            tau: out.generalized_force,
            contact: ContactModel {
                force_without_rotors: out.contact_force_without_rotors,
                normal: out.normal,
                force_per_generalized_force: out.contact_force_per_generalized_force,
            },
        });
        let (thrusts, tau_omega, unallocated, saturated) =
            realise(t, &self.rotors, self.allocator.as_mut(), geom, &q, &out)
                .ok_or(SimulationError::Allocation { t })?;
        self.produced.set(t, thrusts);
        self.thrusts_since_now(t, &thrusts);
        Ok(Held {
            output: out,
            tau_omega,
            thrusts,
            unallocated,
            saturated,
            b_t: geom.b().transpose(),
            q,
        })
    }

    /// Whether the rotors are their commands (no lag, unit gains).
    fn ideal_rotors(&self) -> bool {
        self.produced.response.is_ideal() && self.gains == Vector6::repeat(1.0)
    }

    /// The held command as the rotors produce it now: (thrusts (N), τ in ω
    /// coordinates).
    fn in_force(&self, h: &Held) -> Result<(Vector6<f64>, Vector3<f64>), SimulationError> {
        if self.ideal_rotors() {
            return Ok((h.thrusts, h.tau_omega));
        }
        let t = self.plant.t;
        let s = self.plant.state;
        let f = self.gains.component_mul(&self.produced.at(t));
        let (geom, _) = self
            .plant
            .evaluate(&s)
            .map_err(|source| SimulationError::Plant { t, source })?;
        Ok((f, geom.b().transpose() * self.rotors.wrench(&s.q, &f)))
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
        let (thrusts, tau_omega) = self.in_force(&applied)?;
        let mut sample = sample_of(
            &self.plant,
            &self.law,
            &self.rotors,
            &thrusts,
            &tau_omega,
            &applied.unallocated,
        )?;
        sample.events = contact_events::of(&sample.contact_force, self.friction);
        if let Some(p) = self.governor.as_ref().and_then(Governor::progress) {
            // The error the law saw: against the governed target, held
            // since the last control instant.
            sample.error = applied.output.error;
            sample.path_time = p.path_time;
            sample.path_rate = p.rate;
        }
        Ok(sample)
    }

    /// Checks the contact under the held command at the current instant:
    /// records lift-off and slip, and stops the run at a lift-off if the
    /// scenario says so.
    fn check_contact(&mut self) -> Result<(), SimulationError> {
        let Some(h) = self.held else {
            return Ok(());
        };
        let (thrusts, tau_omega) = self.in_force(&h)?;
        let s = sample_of(
            &self.plant,
            &self.law,
            &self.rotors,
            &thrusts,
            &tau_omega,
            &h.unallocated,
        )?;
        let bits = self.contact.record(s.t, &s.contact_force, self.friction);
        if bits & contact_events::CONTACT_LOST != 0
            && self.on_contact_loss == ContactLossPolicy::Stop
        {
            return Err(SimulationError::ContactLost {
                t: s.t,
                x: s.contact.x,
                y: s.contact.y,
                normal: s.contact_force.normal,
            });
        }
        Ok(())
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
                self.check_contact()?;
                k += 1;
            }
            if t >= j as f64 * sample_interval - eps {
                let sample = self.sample()?;
                if !period.is_finite() {
                    let bits = self
                        .contact
                        .record(sample.t, &sample.contact_force, self.friction);
                    if bits & contact_events::CONTACT_LOST != 0
                        && self.on_contact_loss == ContactLossPolicy::Stop
                    {
                        return Err(SimulationError::ContactLost {
                            t: sample.t,
                            x: sample.contact.x,
                            y: sample.contact.y,
                            normal: sample.contact_force.normal,
                        });
                    }
                }
                on_sample(&sample);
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
        let ideal_rotors = self.ideal_rotors();
        let result = match (self.mode, self.held) {
            (ControlMode::ZeroOrderHold { .. }, Some(h)) if ideal_rotors => {
                let held = StageInput {
                    generalized_force: h.tau_omega,
                    aux_rate: Vector3::zeros(),
                };
                self.plant.advance_to(t_next, |_| Ok(held))
            }
            (ControlMode::ZeroOrderHold { .. }, Some(h)) => {
                // The thrusts follow their response within the hold.
                let (rotors, produced, gains) = (self.rotors, self.produced, self.gains);
                self.plant.advance_to(t_next, |stage| {
                    let f = gains.component_mul(&produced.at(stage.t));
                    Ok(StageInput {
                        generalized_force: h.b_t * rotors.wrench(&h.q, &f),
                        aux_rate: Vector3::zeros(),
                    })
                })
            }
            _ => {
                let law = &self.law;
                let body = self.model;
                let exact_model = body == self.plant.body;
                let rotors = self.rotors;
                let mut allocator = self.allocator.as_mut();
                self.plant.advance_to(t_next, |stage| {
                    let model_terms;
                    let terms = if exact_model {
                        stage.terms
                    } else {
                        model_terms = body.terms(stage.geom, &stage.state.q, &stage.state.omega);
                        &model_terms
                    };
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
                        terms,
                    );
                    let (_, tau, _, saturated) = realise(
                        stage.t,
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

fn positive(v: f64) -> bool {
    v.is_finite() && v > 0.0
}
