//! Scenario parameters as TOML, with `key=value` overrides.
//!
//! Every parameter of a [`Scenario`] has a key here; unknown keys are
//! errors that name the key. The defaults come from the model's presets, so
//! there is one source for the paper's numbers.

use nalgebra::{Matrix3, UnitQuaternion, Vector2, Vector3};
use rollo_model::allocation::bounded::AllocatorSettings;
use rollo_model::allocation::response::RotorResponse;
use rollo_model::control::{AngularVelocityReference, Gains, Law, TrajectoryReference};
use rollo_model::dynamics::Drag;
use rollo_model::governor::GovernorSettings;
use rollo_model::simulation::{Actuation, ContactLossPolicy, InitialMotion, PlantRotors, Scenario};
use rollo_model::terrain::AnalyticTerrain;
use serde::{Deserialize, Serialize};

use crate::error::{Invalid, invalid};

mod overrides;
mod rotors;
pub use overrides::ParamError;

/// The longest run a scenario may ask (s): one day (`rollo sim` keeps its
/// run's rows in memory, a row every 10 ms; the set streams them to disk).
pub const MAX_DURATION_S: f64 = 86_400.0;

/// Every parameter of a scenario. SI units; frames as in MODEL.md.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioConfig {
    /// Mass m (kg).
    pub mass: f64,
    /// Radius R (m).
    pub radius: f64,
    /// Body inertia J_b, rows (kg·m²); default the thin shell (2/3) m R² I₃.
    pub inertia: Option<[[f64; 3]; 3]>,
    /// Gravity (m/s²).
    pub gravity: f64,
    /// Drag on or off.
    pub drag: bool,
    /// ρ (kg/m³).
    pub air_density: f64,
    /// C_d.
    pub drag_coefficient: f64,
    /// A_d (m²); default πR².
    pub drag_area: Option<f64>,
    /// Wind (m/s, inertial).
    pub wind: [f64; 3],
    /// The terrain: the model's own type, a table tagged by `kind`.
    pub terrain: AnalyticTerrain,
    /// Initial contact x (m).
    pub x0: f64,
    /// Initial contact y (m).
    pub y0: f64,
    /// Initial orientation as roll, pitch, yaw (rad).
    pub orientation0: [f64; 3],
    /// Initial ω (rad/s, inertial); exclusive with `contact_velocity0`.
    pub omega0: Option<[f64; 3]>,
    /// Initial [ẋ_C, ẏ_C] (m/s); exclusive with `omega0`.
    pub contact_velocity0: Option<[f64; 2]>,
    /// Initial ψ̇ (rad/s), with `contact_velocity0`.
    pub psi_dot0: f64,
    /// "angular-velocity" (eq 18) or "trajectory" (eq 28).
    pub law: String,
    /// K_p per axis (1/s²) (trajectory law).
    pub kp: [f64; 3],
    /// K_v per axis (1/s).
    pub kv: [f64; 3],
    /// K_i per axis (1/s³) (trajectory law).
    pub ki: [f64; 3],
    /// The reference: a table tagged by `kind`, read as the law's own
    /// reference type (`AngularVelocityReference` or `TrajectoryReference`)
    /// when the scenario is built.
    pub reference: toml::Value,
    /// Duration (s).
    pub duration: f64,
    /// Largest RK4 step (s).
    pub step: f64,
    /// Concavity margin: refuse where 1 − Rκ ≤ this.
    pub concavity_margin: f64,
    /// Settle band as a fraction of |e(0)|.
    pub settle_fraction: f64,
    /// "ideal" (unbounded thrusts, the paper's assumption) or "bounded"
    /// (thrust limits, the bounded allocator).
    pub actuators: String,
    /// Hexacopter arm length (m).
    pub rotor_arm: f64,
    /// Alternating tilt of the thrust axes about their arms (degrees).
    pub rotor_tilt_deg: f64,
    /// Reaction-torque coefficient k (m).
    pub rotor_torque_coefficient: f64,
    /// Lower thrust bound f_min (N).
    pub thrust_min: f64,
    /// Upper thrust bound f_max (N).
    pub thrust_max: f64,
    /// Priority weights of the three components of τ when saturated.
    pub allocation_weights: [f64; 3],
    /// Preferred thrusts f_ref (N).
    pub preferred_thrust: [f64; 6],
    /// Normal-force margin the allocator keeps where it can (N).
    pub normal_force_margin: f64,
    /// Margin on μ the allocator keeps where it can: its friction pyramid
    /// is inscribed in the cone of `friction` − this (dimensionless).
    pub friction_margin: f64,
    /// The bounded allocator keeps the contact before the motion (true on the
    /// robot presets; false, the paper's priority, on the paper's).
    pub contact_first: bool,
    /// Friction coefficient μ of the contact: the allocator's cone, the
    /// governor's, and the plant's slip check.
    pub friction: f64,
    /// The rotors' nominal time constant T (s): each thrust follows its
    /// command as ḟ = (u − f)/T (0: at once, the paper's rotors). The
    /// allocator and the governor know it; the plant's rotors have it
    /// unless `[plant]` says otherwise.
    pub rotor_time_constant_s: f64,
    /// With a nominal time constant: the bounded allocator asks of each
    /// command what the rotors will produce this long after it (s), so that
    /// they answer faster than their lag and the contact holds for what they
    /// produce; 0: it asks it of the command.
    pub rotor_lead_s: f64,
    /// The rotors' nominal largest rate of change of thrust (N/s); absent: none.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rotor_rate_limit_n_per_s: Option<f64>,
    /// What a lift-off (λ·n < 0) does: `flag` (an event, the run goes on) or
    /// `stop` (the run ends there, as at a concavity).
    pub on_contact_loss: ContactLossPolicy,
    /// Shape the reference with the governor (`[governor]`).
    pub governed: bool,
    /// The governor's settings (used when `governed`).
    pub governor: GovernorSettings,
    /// Identify the robot's mass, drag and rotor gains while it runs and
    /// control with them (`rollo sim` only so far; the process set refuses it).
    pub identify: bool,
    /// The plant's true values where they differ from the controller's
    /// model above (model error).
    pub plant: PlantTruth,
}

/// The plant's true body where it differs from the controller's model
/// (`[plant]`); an absent key is the model's value.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlantTruth {
    /// True mass (kg).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mass: Option<f64>,
    /// True J_b is the model's times this (dimensionless).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub inertia_scale: Option<f64>,
    /// True C_d.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub drag_coefficient: Option<f64>,
    /// The rotors' true time constant (s).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rotor_time_constant_s: Option<f64>,
    /// The rotors' true largest rate of change of thrust (N/s).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rotor_rate_limit_n_per_s: Option<f64>,
    /// Each rotor's true thrust per unit of its command (dimensionless).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rotor_gains: Option<[f64; 6]>,
}

impl ScenarioConfig {
    /// The configuration of a model preset.
    pub fn from_scenario(s: &Scenario) -> Self {
        let thin_shell = Matrix3::identity() * (2.0 / 3.0 * s.body.mass * s.body.radius.powi(2));
        let inertia = (s.body.inertia_body != thin_shell).then(|| {
            let m = s.body.inertia_body;
            [0, 1, 2].map(|i| [m[(i, 0)], m[(i, 1)], m[(i, 2)]])
        });
        let drag = s
            .body
            .drag
            .unwrap_or(Drag::default_for_radius(s.body.radius));
        let default_area = std::f64::consts::PI * s.body.radius.powi(2);
        let (roll, pitch, yaw) = s.initial_orientation.euler_angles();
        // MODEL.md's default geometry is written with its own round numbers.
        let r = &s.rotors;
        let default = rollo_model::allocation::RotorGeometry::tilted_hexacopter(
            0.15,
            30f64.to_radians(),
            r.torque_coefficient,
            r.thrust_min,
            r.thrust_max,
        );
        let (arm, tilt_deg) = if default == *r {
            (0.15, 30.0)
        } else {
            (
                r.rotors[0].position.norm(),
                r.rotors[0].axis.z.clamp(-1.0, 1.0).acos().to_degrees(),
            )
        };
        let alloc = match s.actuation {
            Actuation::Bounded(a) => a,
            // The paper's presets: its priority, the motion first.
            Actuation::Ideal => AllocatorSettings {
                contact_first: false,
                ..AllocatorSettings::default()
            },
        };
        let (omega0, contact_velocity0, psi_dot0) = match s.initial_motion {
            InitialMotion::AngularVelocity(w) => (Some([w.x, w.y, w.z]), None, 0.0),
            InitialMotion::ContactVelocity { velocity, psi_dot } => {
                (None, Some([velocity.x, velocity.y]), psi_dot)
            }
        };
        let (law, kp, kv, ki, reference) = match &s.law {
            Law::AngularVelocity { kv, reference } => (
                "angular-velocity",
                [0.0; 3],
                (*kv).into(),
                [0.0; 3],
                toml::Value::try_from(reference),
            ),
            Law::Trajectory { gains, reference } => (
                "trajectory",
                gains.kp.into(),
                gains.kv.into(),
                gains.ki.into(),
                toml::Value::try_from(reference),
            ),
        };
        let reference = reference.expect("a model reference is a TOML table");
        Self {
            mass: s.body.mass,
            radius: s.body.radius,
            inertia,
            gravity: s.body.gravity,
            drag: s.body.drag.is_some(),
            air_density: drag.air_density,
            drag_coefficient: drag.coefficient,
            drag_area: ((drag.area - default_area).abs() > 1e-15).then_some(drag.area),
            wind: drag.wind.into(),
            terrain: s.terrain.clone(),
            x0: s.initial_contact.x,
            y0: s.initial_contact.y,
            orientation0: [roll, pitch, yaw],
            omega0,
            contact_velocity0,
            psi_dot0,
            law: law.into(),
            kp,
            kv,
            ki,
            reference,
            duration: s.duration,
            step: s.max_step,
            concavity_margin: s.concavity_margin,
            settle_fraction: 0.02,
            actuators: match s.actuation {
                Actuation::Ideal => "ideal".into(),
                Actuation::Bounded(_) => "bounded".into(),
            },
            rotor_arm: arm,
            rotor_tilt_deg: tilt_deg,
            rotor_torque_coefficient: s.rotors.torque_coefficient,
            thrust_min: s.rotors.thrust_min,
            thrust_max: s.rotors.thrust_max,
            allocation_weights: alloc.weights.into(),
            preferred_thrust: alloc.preferred.into(),
            normal_force_margin: alloc.normal_force_margin,
            friction_margin: alloc.friction_margin,
            rotor_lead_s: alloc.rotor_lead_s,
            contact_first: alloc.contact_first,
            friction: s.friction,
            rotor_time_constant_s: s.rotor_response.time_constant_s,
            rotor_rate_limit_n_per_s: s
                .rotor_response
                .rate_limit_n_per_s
                .is_finite()
                .then_some(s.rotor_response.rate_limit_n_per_s),
            on_contact_loss: s.on_contact_loss,
            governed: s.governor.is_some(),
            governor: s.governor.unwrap_or_default(),
            identify: s.identification.is_some(),
            plant: match s.plant_body {
                None => PlantTruth::default(),
                Some(p) => PlantTruth {
                    mass: (p.mass != s.body.mass).then_some(p.mass),
                    inertia_scale: (p.inertia_body != s.body.inertia_body)
                        .then(|| p.inertia_body[(0, 0)] / s.body.inertia_body[(0, 0)]),
                    drag_coefficient: match (p.drag, s.body.drag) {
                        (Some(a), Some(b)) if a.coefficient != b.coefficient => Some(a.coefficient),
                        _ => None,
                    },
                    ..PlantTruth::default()
                },
            }
            .with_rotors(s),
        }
    }

    /// The model scenario these parameters describe, checked: every error
    /// names the key at fault.
    pub fn build(&self, name: &str) -> Result<Scenario, Invalid> {
        let positive = |key: &str, v: f64| -> Result<(), Invalid> {
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(
                    key,
                    format!("must be a positive finite number, got {v}"),
                ));
            }
            Ok(())
        };
        positive("mass", self.mass)?;
        positive("radius", self.radius)?;
        positive("gravity", self.gravity)?;
        positive("duration", self.duration)?;
        if self.duration > MAX_DURATION_S {
            return Err(invalid(
                "duration",
                format!(
                    "at most {MAX_DURATION_S} s (a day: the run's record is kept in memory), got {}",
                    self.duration
                ),
            ));
        }
        positive("step", self.step)?;
        positive("air_density", self.air_density)?;
        positive("drag_coefficient", self.drag_coefficient)?;
        if !(0.0..1.0).contains(&self.concavity_margin) {
            return Err(invalid(
                "concavity_margin",
                format!("must lie in [0, 1), got {}", self.concavity_margin),
            ));
        }
        if !(self.settle_fraction > 0.0 && self.settle_fraction < 1.0) {
            return Err(invalid(
                "settle_fraction",
                format!("must lie in (0, 1), got {}", self.settle_fraction),
            ));
        }
        let inertia_body = match self.inertia {
            Some(rows) => {
                let m = Matrix3::from_fn(|i, j| rows[i][j]);
                if (m - m.transpose()).norm() > 1e-12 * m.norm() || m.cholesky().is_none() {
                    return Err(invalid(
                        "inertia",
                        format!("must be symmetric positive definite, got {rows:?}"),
                    ));
                }
                m
            }
            None => Matrix3::identity() * (2.0 / 3.0 * self.mass * self.radius.powi(2)),
        };
        let area = self
            .drag_area
            .unwrap_or(std::f64::consts::PI * self.radius.powi(2));
        positive("drag_area", area)?;
        let body = rollo_model::dynamics::Body {
            mass: self.mass,
            radius: self.radius,
            inertia_body,
            gravity: self.gravity,
            drag: self.drag.then_some(Drag {
                air_density: self.air_density,
                coefficient: self.drag_coefficient,
                area,
                wind: self.wind.into(),
            }),
        };
        let initial_motion = match (self.omega0, self.contact_velocity0) {
            (Some(w), None) => InitialMotion::AngularVelocity(w.into()),
            (None, Some(v)) => InitialMotion::ContactVelocity {
                velocity: Vector2::from(v),
                psi_dot: self.psi_dot0,
            },
            (None, None) => InitialMotion::AngularVelocity(Vector3::zeros()),
            (Some(_), Some(_)) => {
                return Err(invalid(
                    "omega0",
                    "and `contact_velocity0`: give one initial motion, not both",
                ));
            }
        };
        let law = match self.law.as_str() {
            "angular-velocity" => Law::AngularVelocity {
                kv: self.kv.into(),
                reference: self.reference_as("angular-velocity", "trajectory")?,
            },
            "trajectory" => Law::Trajectory {
                gains: Gains {
                    kp: self.kp.into(),
                    kv: self.kv.into(),
                    ki: self.ki.into(),
                },
                reference: self.reference_as("trajectory", "angular-velocity")?,
            },
            other => {
                return Err(invalid(
                    "law",
                    format!("`{other}` is not a law; use `angular-velocity` or `trajectory`"),
                ));
            }
        };
        for (key, g) in [("kp", self.kp), ("kv", self.kv), ("ki", self.ki)] {
            if g.iter().any(|v| !v.is_finite() || *v < 0.0) {
                return Err(invalid(
                    key,
                    format!("gains must be finite and non-negative, got {g:?}"),
                ));
            }
        }
        let rotors = rollo_model::allocation::RotorGeometry::tilted_hexacopter(
            self.rotor_arm,
            self.rotor_tilt_deg.to_radians(),
            self.rotor_torque_coefficient,
            self.thrust_min,
            self.thrust_max,
        );
        rotors.check().map_err(|e| {
            invalid(
                "rotor_arm",
                format!("with `rotor_tilt_deg`, `rotor_torque_coefficient`, `thrust_min`, `thrust_max`: {e}"),
            )
        })?;
        if !(self.friction.is_finite() && self.friction > 0.0) {
            return Err(invalid(
                "friction",
                format!("must be positive, got {}", self.friction),
            ));
        }
        if !(self.normal_force_margin.is_finite() && self.normal_force_margin >= 0.0) {
            return Err(invalid(
                "normal_force_margin",
                format!("must be non-negative, got {}", self.normal_force_margin),
            ));
        }
        if self
            .allocation_weights
            .iter()
            .any(|w| !(w.is_finite() && *w > 0.0))
        {
            return Err(invalid(
                "allocation_weights",
                format!("must be positive, got {:?}", self.allocation_weights),
            ));
        }
        let actuation = match self.actuators.as_str() {
            "ideal" => Actuation::Ideal,
            "bounded" => Actuation::Bounded(AllocatorSettings {
                weights: self.allocation_weights.into(),
                preferred: self.preferred_thrust.into(),
                normal_force_margin: self.normal_force_margin,
                friction: self.friction,
                friction_margin: self.friction_margin,
                rotor_lead_s: self.rotor_lead_s,
                contact_first: self.contact_first,
                ..AllocatorSettings::default()
            }),
            other => {
                return Err(invalid(
                    "actuators",
                    format!("`{other}` is not known; use `ideal` or `bounded`"),
                ));
            }
        };
        if !(self.friction_margin.is_finite()
            && (0.0..self.friction).contains(&self.friction_margin))
        {
            return Err(invalid(
                "friction_margin",
                format!(
                    "must lie in [0, friction = {}), got {}",
                    self.friction, self.friction_margin
                ),
            ));
        }
        if !(self.rotor_lead_s.is_finite() && self.rotor_lead_s >= 0.0) {
            return Err(invalid(
                "rotor_lead_s",
                format!("must be a finite number ≥ 0 s, got {}", self.rotor_lead_s),
            ));
        }
        if let Err(key) = self.governor.check() {
            return Err(invalid(
                format!("governor.{key}"),
                "must be a positive finite number",
            ));
        }
        let plant_body = self.plant_body(&body)?;
        let rotor_response = self.rotor_response()?;
        let plant_rotors = self.plant_rotors(&rotor_response)?;
        let [r, p, y] = self.orientation0;
        let scenario = Scenario {
            plant_body,
            rotor_response,
            plant_rotors,
            governor: self.governed.then_some(self.governor),
            identification: self
                .identify
                .then(rollo_model::identification::IdentificationSettings::default),
            friction: self.friction,
            on_contact_loss: self.on_contact_loss,
            name: name.into(),
            body,
            terrain: check_terrain(&self.terrain)?,
            law,
            initial_contact: Vector2::new(self.x0, self.y0),
            initial_orientation: UnitQuaternion::from_euler_angles(r, p, y),
            initial_motion,
            duration: self.duration,
            max_step: self.step,
            concavity_margin: self.concavity_margin,
            rotors,
            actuation,
        };
        scenario.check_rollable().map_err(|e| {
            invalid(
                "terrain",
                format!(
                    "with `radius`, `x0`, `y0`, `reference`: the sphere (radius {} m) cannot roll there: {e}",
                    self.radius
                ),
            )
        })?;
        Ok(scenario)
    }

    /// The plant's body from `[plant]` on top of the model's, or `None` if
    /// it is the model's.
    fn plant_body(
        &self,
        model: &rollo_model::dynamics::Body,
    ) -> Result<Option<rollo_model::dynamics::Body>, Invalid> {
        let p = self.plant;
        let mut body = *model;
        for (key, v) in [
            ("plant.mass", p.mass),
            ("plant.inertia_scale", p.inertia_scale),
            ("plant.drag_coefficient", p.drag_coefficient),
        ] {
            if let Some(v) = v
                && !(v.is_finite() && v > 0.0)
            {
                return Err(invalid(
                    key,
                    format!("must be a positive finite number, got {v}"),
                ));
            }
        }
        if let Some(m) = p.mass {
            body.mass = m;
        }
        if let Some(k) = p.inertia_scale {
            body.inertia_body *= k;
        }
        if let (Some(c), Some(d)) = (p.drag_coefficient, body.drag.as_mut()) {
            d.coefficient = c;
        }
        Ok((body != *model).then_some(body))
    }

    /// The reference read as law `law`'s own type; a reference of the other
    /// law is named as such.
    fn reference_as<R: serde::de::DeserializeOwned>(
        &self,
        law: &str,
        other_law: &str,
    ) -> Result<R, Invalid> {
        self.reference
            .clone()
            .try_into()
            .map_err(|e: toml::de::Error| {
                let kind = self.reference.get("kind").and_then(|k| k.as_str());
                let other = match other_law {
                    "trajectory" => {
                        toml::Value::try_into::<TrajectoryReference>(self.reference.clone()).is_ok()
                    }
                    _ => toml::Value::try_into::<AngularVelocityReference>(self.reference.clone())
                        .is_ok(),
                };
                match kind {
                    Some(k) if other => invalid(
                        "reference",
                        format!(
                            "kind `{k}` is a{} {other_law} reference; law `{law}` takes {}",
                            if other_law.starts_with('a') { "n" } else { "" },
                            if law == "trajectory" {
                                "`circle`, `figure-eight` or `waypoints`"
                            } else {
                                "`paper-angular-velocity` or `constant-angular-velocity`"
                            }
                        ),
                    ),
                    _ => invalid("reference", e.message()),
                }
            })
    }
}

/// The terrain's parameters checked (errors name the key).
pub fn check_terrain(t: &AnalyticTerrain) -> Result<AnalyticTerrain, Invalid> {
    match t {
        AnalyticTerrain::SinusoidalHills {
            wavelength_x,
            wavelength_y,
            ..
        } if !(*wavelength_x > 0.0 && *wavelength_y > 0.0) => {
            return Err(invalid(
                "terrain.wavelength_x/_y",
                "wavelengths must be positive",
            ));
        }
        AnalyticTerrain::GaussianBumps { bumps } => {
            if bumps.is_empty() {
                return Err(invalid("terrain.bumps", "at least one bump"));
            }
            for (i, b) in bumps.iter().enumerate() {
                if !(b.width.is_finite() && b.width > 0.0) {
                    return Err(invalid(
                        format!("terrain.bumps[{i}].width"),
                        format!("must be positive, got {}", b.width),
                    ));
                }
            }
        }
        _ => {}
    }
    Ok(t.clone())
}

/// Applies arbitrary text as `--param` overrides (one per line, at most
/// eight) to the paper's trajectory scenario and builds it: an error or a
/// scenario, never a panic. The body of the `scenario` fuzz target
/// (`fuzz/`) and of its regression test.
#[doc(hidden)]
pub fn exercise(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let pairs: Vec<String> = text.lines().take(8).map(str::to_string).collect();
    let base =
        ScenarioConfig::from_scenario(&rollo_model::simulation::Scenario::paper_trajectory());
    if let Ok(cfg) = base.with_overrides(None, &pairs) {
        let _ = cfg.build("fuzz");
    }
}

#[cfg(test)]
mod tests;
