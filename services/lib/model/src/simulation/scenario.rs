//! The paper's scenarios and the robot presets: what a closed-loop run is of.

use super::*;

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
    /// The plant's true body where it differs from the controller's model
    /// `body` (model error); `None`: the model is exact.
    pub plant_body: Option<Body>,
    /// How the rotors answer their commands as the controller knows it
    /// (the deployment's nominal response: the allocator's and the
    /// governor's).
    pub rotor_response: RotorResponse,
    /// The plant's true rotors where they differ from the model's; `None`:
    /// `rotor_response` and unit gains.
    pub plant_rotors: Option<PlantRotors>,
    /// The reference governor, or `None` for the reference as it is (the paper's).
    pub governor: Option<GovernorSettings>,
    /// Friction coefficient μ of the contact: above it the sphere slips.
    pub friction: f64,
    /// What a lift-off (λ·n < 0) does to the run.
    pub on_contact_loss: ContactLossPolicy,
    /// Identify the robot's mass, drag and rotor gains while it runs and
    /// control with them ([`crate::identification`]); `None`: the model's.
    pub identification: Option<IdentificationSettings>,
}

/// The plant's true rotors (model error in the actuators).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantRotors {
    /// How each rotor's thrust follows its command.
    pub response: RotorResponse,
    /// Each rotor's thrust per unit of its command (dimensionless; 1: the model's).
    pub gains: [f64; 6],
}

/// The robot presets' rotor lead (s): with a rotor time constant
/// (`rotor_time_constant_s`), the allocator asks of each command what the
/// rotors produce 5 ms after it. Inert with the presets' ideal rotors.
/// Measured on `robot-trajectory` with T = 30 ms: path rms 11.1 cm without
/// a lead, 3.6 cm with 2–5 ms, 3.7 cm with 7 ms; slips at 2–3 ms, none at 5.
pub const ROBOT_ROTOR_LEAD_S: f64 = 0.005;

/// The robot presets' normal-force margin (N): a 20 % weight error of the
/// paper's 1 kg robot, and half a newton more.
pub const ROBOT_NORMAL_FORCE_MARGIN: f64 = 2.5;

/// What a run does when the contact force says the sphere would leave the
/// ground (the plant cannot fly it: it would otherwise keep it on the
/// surface regardless).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "kebab-case")
)]
pub enum ContactLossPolicy {
    /// Record it as an event and go on (the paper's assumption of contact).
    Flag,
    /// Stop the run there, as for a concavity the sphere cannot touch.
    Stop,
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
            plant_body: None,
            rotor_response: RotorResponse::IDEAL,
            plant_rotors: None,
            governor: None,
            friction: AllocatorSettings::default().friction,
            on_contact_loss: ContactLossPolicy::Flag,
            identification: None,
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
            plant_body: None,
            rotor_response: RotorResponse::IDEAL,
            plant_rotors: None,
            governor: None,
            friction: AllocatorSettings::default().friction,
            on_contact_loss: ContactLossPolicy::Flag,
            identification: None,
        }
    }

    /// The paper's circle on its bowl with MODEL.md's real rotors: bounded
    /// thrusts (0–6 N, contact kept first), the reference governor, ψ fed
    /// back with what the rotors leave once x and y are served (allocation
    /// weight 0.05), a small integral term, and a lift-off stopping the run.
    /// The normal-force margin, 2.5 N, covers a 20 % error in the model's
    /// weight (0.2 m g ≈ 2 N).
    pub fn robot_trajectory() -> Self {
        let mut s = Self::paper_trajectory();
        s.name = "robot-trajectory".into();
        s.law = Law::Trajectory {
            gains: Gains {
                kp: Vector3::new(10.0, 10.0, 4.0),
                kv: Vector3::new(5.0, 5.0, 4.0),
                ki: Vector3::new(2.0, 2.0, 0.0),
            },
            reference: TrajectoryReference::paper_circle(),
        };
        s.actuation = Actuation::Bounded(AllocatorSettings {
            weights: Vector3::new(1.0, 1.0, 0.05),
            normal_force_margin: ROBOT_NORMAL_FORCE_MARGIN,
            rotor_lead_s: ROBOT_ROTOR_LEAD_S,
            ..AllocatorSettings::default()
        });
        s.governor = Some(GovernorSettings {
            normal_force_margin: ROBOT_NORMAL_FORCE_MARGIN,
            ..GovernorSettings::default()
        });
        s.on_contact_loss = ContactLossPolicy::Stop;
        s
    }

    /// The paper's angular-velocity profile with MODEL.md's real rotors and
    /// the governor, on the paper's crater but started on its rim (at
    /// (−1.5, −1.5) m) instead of on its 67° wall, which no 6 N rotors hold.
    pub fn robot_angular_velocity() -> Self {
        let mut s = Self::paper_angular_velocity();
        s.name = "robot-angular-velocity".into();
        s.initial_contact = Vector2::new(-1.5, -1.5);
        s.actuation = Actuation::Bounded(AllocatorSettings {
            normal_force_margin: ROBOT_NORMAL_FORCE_MARGIN,
            rotor_lead_s: ROBOT_ROTOR_LEAD_S,
            ..AllocatorSettings::default()
        });
        s.governor = Some(GovernorSettings {
            transition_acceleration: 4.0,
            lag_tolerance: 1.0,
            normal_force_margin: ROBOT_NORMAL_FORCE_MARGIN,
            ..GovernorSettings::default()
        });
        s.on_contact_loss = ContactLossPolicy::Stop;
        s
    }

    /// A scenario by its name.
    pub fn by_name(name: &str) -> Option<Self> {
        match name {
            "paper-angular-velocity" => Some(Self::paper_angular_velocity()),
            "paper-trajectory" => Some(Self::paper_trajectory()),
            "robot-angular-velocity" => Some(Self::robot_angular_velocity()),
            "robot-trajectory" => Some(Self::robot_trajectory()),
            _ => None,
        }
    }

    /// The names [`Scenario::by_name`] knows.
    pub const NAMES: [&'static str; 4] = [
        "paper-angular-velocity",
        "paper-trajectory",
        "robot-angular-velocity",
        "robot-trajectory",
    ];

    /// The plant's true body: `plant_body`, else the model's.
    pub fn true_body(&self) -> Body {
        self.plant_body.unwrap_or(self.body)
    }

    /// The plant's true rotors: `plant_rotors`, else the nominal response
    /// with unit gains.
    pub fn true_rotors(&self) -> PlantRotors {
        self.plant_rotors.unwrap_or(PlantRotors {
            response: self.rotor_response,
            gains: [1.0; 6],
        })
    }

    /// The axes of τ the allocator serves first: x and y of a governed path
    /// (ψ takes what is left, by design), every axis otherwise.
    pub fn primary_axes(&self) -> [bool; 3] {
        match self.law {
            Law::Trajectory { .. } if self.governor.is_some() => [true, true, false],
            _ => [true, true, true],
        }
    }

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

/// The actuators of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Actuation {
    /// Unbounded thrusts, minimum norm (the paper's assumption).
    Ideal,
    /// MODEL.md's rotor bounds, with the bounded allocator.
    Bounded(AllocatorSettings),
}
