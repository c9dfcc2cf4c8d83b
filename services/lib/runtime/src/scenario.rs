//! Scenario parameters as TOML, with `key=value` overrides.
//!
//! Every parameter of a [`Scenario`] has a key here; unknown keys are
//! errors that name the key. The defaults come from the model's presets, so
//! there is one source for the paper's numbers.

use anyhow::{Context, Result, anyhow, bail};
use nalgebra::{Matrix3, UnitQuaternion, Vector2, Vector3};
use rollo_model::allocation::bounded::AllocatorSettings;
use rollo_model::control::{
    AngularVelocityReference, Gains, Law, TrajectoryReference, WaypointPath,
};
use rollo_model::dynamics::Drag;
use rollo_model::simulation::{Actuation, InitialMotion, Scenario};
use rollo_model::terrain::{AnalyticTerrain, GaussianBump};
use serde::{Deserialize, Serialize};

/// A terrain, by kind and parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum TerrainConfig {
    /// h = height (m).
    Plane {
        /// Height (m).
        height: f64,
    },
    /// h = height + slope_x x + slope_y y.
    InclinedPlane {
        /// Height at the origin (m).
        height: f64,
        /// ∂h/∂x.
        slope_x: f64,
        /// ∂h/∂y.
        slope_y: f64,
    },
    /// h = amplitude sin(2πx/λx + φx) sin(2πy/λy + φy).
    SinusoidalHills {
        /// Amplitude (m).
        amplitude: f64,
        /// λx (m).
        wavelength_x: f64,
        /// λy (m).
        wavelength_y: f64,
        /// φx (rad).
        #[serde(default)]
        phase_x: f64,
        /// φy (rad).
        #[serde(default)]
        phase_y: f64,
    },
    /// Σ aᵢ exp(cᵢ − ((x − x0ᵢ)² + (y − y0ᵢ)²)/wᵢ²).
    GaussianBumps {
        /// The bumps.
        bumps: Vec<BumpConfig>,
    },
}

/// One Gaussian bump.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BumpConfig {
    /// a (m).
    pub amplitude: f64,
    /// c.
    #[serde(default)]
    pub offset: f64,
    /// w (m).
    pub width: f64,
    /// x0 (m).
    #[serde(default)]
    pub x0: f64,
    /// y0 (m).
    #[serde(default)]
    pub y0: f64,
}

/// A reference for either law.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum ReferenceConfig {
    /// The paper's ω_d(t) (angular-velocity law).
    PaperAngularVelocity,
    /// A constant ω_d (rad/s) (angular-velocity law).
    ConstantAngularVelocity {
        /// ω_d (rad/s, inertial).
        omega: [f64; 3],
    },
    /// A circle (trajectory law).
    Circle {
        /// Centre (m).
        centre: [f64; 2],
        /// Radius (m).
        radius: f64,
        /// Rate (rad/s).
        rate: f64,
        /// Phase (rad).
        #[serde(default)]
        phase: f64,
    },
    /// A lemniscate of Gerono (trajectory law).
    FigureEight {
        /// Centre (m).
        centre: [f64; 2],
        /// Half-width along x (m).
        half_width: f64,
        /// Height along y (m).
        height: f64,
        /// Rate (rad/s).
        rate: f64,
    },
    /// A C² path through `[t, x, y, psi]` waypoints (s, m, m, rad) (trajectory law).
    Waypoints {
        /// The waypoints.
        points: Vec<[f64; 4]>,
    },
}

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
    /// The terrain.
    pub terrain: TerrainConfig,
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
    /// The reference.
    pub reference: ReferenceConfig,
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
    /// Friction coefficient μ of the contact.
    pub friction: f64,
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
            Actuation::Ideal => AllocatorSettings::default(),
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
                match reference {
                    AngularVelocityReference::Paper => ReferenceConfig::PaperAngularVelocity,
                    AngularVelocityReference::Constant(w) => {
                        ReferenceConfig::ConstantAngularVelocity { omega: (*w).into() }
                    }
                },
            ),
            Law::Trajectory { gains, reference } => (
                "trajectory",
                gains.kp.into(),
                gains.kv.into(),
                gains.ki.into(),
                match reference {
                    TrajectoryReference::Circle {
                        centre,
                        radius,
                        rate,
                        phase,
                    } => ReferenceConfig::Circle {
                        centre: *centre,
                        radius: *radius,
                        rate: *rate,
                        phase: *phase,
                    },
                    TrajectoryReference::FigureEight {
                        centre,
                        half_width,
                        height,
                        rate,
                    } => ReferenceConfig::FigureEight {
                        centre: *centre,
                        half_width: *half_width,
                        height: *height,
                        rate: *rate,
                    },
                    TrajectoryReference::Waypoints(p) => ReferenceConfig::Waypoints {
                        points: p.waypoints().iter().map(|w| [w.0, w.1, w.2, w.3]).collect(),
                    },
                },
            ),
        };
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
            terrain: terrain_config(&s.terrain),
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
            friction: alloc.friction,
        }
    }

    /// The model scenario these parameters describe, checked: every error
    /// names the key at fault.
    pub fn build(&self, name: &str) -> Result<Scenario> {
        let positive = |key: &str, v: f64| -> Result<()> {
            if !(v.is_finite() && v > 0.0) {
                bail!("key `{key}`: must be a positive finite number, got {v}");
            }
            Ok(())
        };
        positive("mass", self.mass)?;
        positive("radius", self.radius)?;
        positive("gravity", self.gravity)?;
        positive("duration", self.duration)?;
        positive("step", self.step)?;
        positive("air_density", self.air_density)?;
        positive("drag_coefficient", self.drag_coefficient)?;
        if !(0.0..1.0).contains(&self.concavity_margin) {
            bail!(
                "key `concavity_margin`: must lie in [0, 1), got {}",
                self.concavity_margin
            );
        }
        if !(self.settle_fraction > 0.0 && self.settle_fraction < 1.0) {
            bail!(
                "key `settle_fraction`: must lie in (0, 1), got {}",
                self.settle_fraction
            );
        }
        let inertia_body = match self.inertia {
            Some(rows) => {
                let m = Matrix3::from_fn(|i, j| rows[i][j]);
                if (m - m.transpose()).norm() > 1e-12 * m.norm() || m.cholesky().is_none() {
                    bail!("key `inertia`: must be symmetric positive definite, got {rows:?}");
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
                bail!("keys `omega0` and `contact_velocity0`: give one initial motion, not both")
            }
        };
        let law = match self.law.as_str() {
            "angular-velocity" => Law::AngularVelocity {
                kv: self.kv.into(),
                reference: match &self.reference {
                    ReferenceConfig::PaperAngularVelocity => AngularVelocityReference::Paper,
                    ReferenceConfig::ConstantAngularVelocity { omega } => {
                        AngularVelocityReference::Constant((*omega).into())
                    }
                    other => bail!(
                        "key `reference`: kind `{}` is a trajectory reference; law `angular-velocity` takes `paper-angular-velocity` or `constant-angular-velocity`",
                        reference_kind(other)
                    ),
                },
            },
            "trajectory" => Law::Trajectory {
                gains: Gains {
                    kp: self.kp.into(),
                    kv: self.kv.into(),
                    ki: self.ki.into(),
                },
                reference: match &self.reference {
                    ReferenceConfig::Circle {
                        centre,
                        radius,
                        rate,
                        phase,
                    } => TrajectoryReference::Circle {
                        centre: *centre,
                        radius: *radius,
                        rate: *rate,
                        phase: *phase,
                    },
                    ReferenceConfig::FigureEight {
                        centre,
                        half_width,
                        height,
                        rate,
                    } => TrajectoryReference::FigureEight {
                        centre: *centre,
                        half_width: *half_width,
                        height: *height,
                        rate: *rate,
                    },
                    ReferenceConfig::Waypoints { points } => TrajectoryReference::Waypoints(
                        WaypointPath::new(
                            &points
                                .iter()
                                .map(|p| (p[0], p[1], p[2], p[3]))
                                .collect::<Vec<_>>(),
                        )
                        .map_err(|e| anyhow!("key `reference.points`: {e}"))?,
                    ),
                    other => bail!(
                        "key `reference`: kind `{}` is an angular-velocity reference; law `trajectory` takes `circle`, `figure-eight` or `waypoints`",
                        reference_kind(other)
                    ),
                },
            },
            other => {
                bail!("key `law`: `{other}` is not a law; use `angular-velocity` or `trajectory`")
            }
        };
        for (key, g) in [("kp", self.kp), ("kv", self.kv), ("ki", self.ki)] {
            if g.iter().any(|v| !v.is_finite() || *v < 0.0) {
                bail!("key `{key}`: gains must be finite and non-negative, got {g:?}");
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
            anyhow!("keys `rotor_arm`, `rotor_tilt_deg`, `rotor_torque_coefficient`, `thrust_min`, `thrust_max`: {e}")
        })?;
        if !(self.friction.is_finite() && self.friction > 0.0) {
            bail!("key `friction`: must be positive, got {}", self.friction);
        }
        if !(self.normal_force_margin.is_finite() && self.normal_force_margin >= 0.0) {
            bail!(
                "key `normal_force_margin`: must be non-negative, got {}",
                self.normal_force_margin
            );
        }
        if self
            .allocation_weights
            .iter()
            .any(|w| !(w.is_finite() && *w > 0.0))
        {
            bail!(
                "key `allocation_weights`: must be positive, got {:?}",
                self.allocation_weights
            );
        }
        let actuation = match self.actuators.as_str() {
            "ideal" => Actuation::Ideal,
            "bounded" => Actuation::Bounded(AllocatorSettings {
                weights: self.allocation_weights.into(),
                preferred: self.preferred_thrust.into(),
                normal_force_margin: self.normal_force_margin,
                friction: self.friction,
                ..AllocatorSettings::default()
            }),
            other => bail!("key `actuators`: `{other}` is not known; use `ideal` or `bounded`"),
        };
        let [r, p, y] = self.orientation0;
        let scenario = Scenario {
            name: name.into(),
            body,
            terrain: build_terrain(&self.terrain)?,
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
            anyhow::anyhow!(
                "keys `terrain`, `radius`, `x0`, `y0`, `reference`: the sphere (radius {} m) cannot roll there: {e}",
                self.radius
            )
        })?;
        Ok(scenario)
    }

    /// Applies overrides: first the TOML file `file` (if any), then each
    /// `key=value` (value in TOML syntax; a bare word is a string). Unknown
    /// keys fail with their name.
    pub fn with_overrides(&self, file: Option<&std::path::Path>, pairs: &[String]) -> Result<Self> {
        let mut table = toml::Table::try_from(self).context("serialising scenario defaults")?;
        if let Some(path) = file {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading parameter file {}", path.display()))?;
            let over: toml::Table = text
                .parse()
                .map_err(|e| anyhow!("parameter file {}: {e}", path.display()))?;
            for (k, v) in over {
                table.insert(k, v);
            }
            let cfg: Self = toml::Value::Table(table.clone()).try_into().map_err(|e| {
                // The merged table has no positions: find the line of the
                // key the error names in the file itself.
                let msg = e.to_string();
                let line = msg
                    .split('`')
                    .nth(1)
                    .and_then(|key| line_of_key(&text, key))
                    .map_or(String::new(), |l| format!(", line {l}"));
                anyhow!("parameter file {}{line}: {e}", path.display())
            })?;
            table = toml::Table::try_from(&cfg)?;
        }
        for pair in pairs {
            let (key, value) = pair
                .split_once('=')
                .ok_or_else(|| anyhow!("--param `{pair}`: expected key=value"))?;
            let key = key.trim();
            let value: toml::Value = match format!("v = {value}").parse::<toml::Table>() {
                Ok(mut t) => t.remove("v").unwrap_or(toml::Value::String(value.into())),
                Err(_) => toml::Value::String(value.trim().into()),
            };
            set_dotted(&mut table, key, value).map_err(|e| anyhow!("--param `{pair}`: {e}"))?;
            let check: Result<Self, _> = toml::Value::Table(table.clone()).try_into();
            if let Err(e) = check {
                bail!("--param `{pair}`: {e}");
            }
        }
        toml::Value::Table(table)
            .try_into()
            .map_err(|e| anyhow!("parameters: {e}"))
    }
}

fn set_dotted(table: &mut toml::Table, key: &str, value: toml::Value) -> Result<()> {
    let mut parts = key.split('.').peekable();
    let mut t = table;
    while let Some(part) = parts.next() {
        if part.is_empty() {
            bail!("empty key segment in `{key}`");
        }
        if parts.peek().is_none() {
            t.insert(part.to_string(), value);
            return Ok(());
        }
        let entry = t
            .entry(part.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        t = entry
            .as_table_mut()
            .ok_or_else(|| anyhow!("key `{part}` in `{key}` is not a table"))?;
    }
    Ok(())
}

fn reference_kind(r: &ReferenceConfig) -> &'static str {
    match r {
        ReferenceConfig::PaperAngularVelocity => "paper-angular-velocity",
        ReferenceConfig::ConstantAngularVelocity { .. } => "constant-angular-velocity",
        ReferenceConfig::Circle { .. } => "circle",
        ReferenceConfig::FigureEight { .. } => "figure-eight",
        ReferenceConfig::Waypoints { .. } => "waypoints",
    }
}

fn terrain_config(t: &AnalyticTerrain) -> TerrainConfig {
    match t {
        AnalyticTerrain::Plane { height } => TerrainConfig::Plane { height: *height },
        AnalyticTerrain::InclinedPlane {
            height,
            slope_x,
            slope_y,
        } => TerrainConfig::InclinedPlane {
            height: *height,
            slope_x: *slope_x,
            slope_y: *slope_y,
        },
        AnalyticTerrain::SinusoidalHills {
            amplitude,
            wavelength_x,
            wavelength_y,
            phase_x,
            phase_y,
        } => TerrainConfig::SinusoidalHills {
            amplitude: *amplitude,
            wavelength_x: *wavelength_x,
            wavelength_y: *wavelength_y,
            phase_x: *phase_x,
            phase_y: *phase_y,
        },
        AnalyticTerrain::GaussianBumps(b) => TerrainConfig::GaussianBumps {
            bumps: b
                .iter()
                .map(|b| BumpConfig {
                    amplitude: b.amplitude,
                    offset: b.offset,
                    width: b.width,
                    x0: b.x0,
                    y0: b.y0,
                })
                .collect(),
        },
    }
}

/// The model terrain of a terrain config, checked (errors name the key).
pub fn build_terrain(t: &TerrainConfig) -> Result<AnalyticTerrain> {
    Ok(match t {
        TerrainConfig::Plane { height } => AnalyticTerrain::Plane { height: *height },
        TerrainConfig::InclinedPlane {
            height,
            slope_x,
            slope_y,
        } => AnalyticTerrain::InclinedPlane {
            height: *height,
            slope_x: *slope_x,
            slope_y: *slope_y,
        },
        TerrainConfig::SinusoidalHills {
            amplitude,
            wavelength_x,
            wavelength_y,
            phase_x,
            phase_y,
        } => {
            if !(*wavelength_x > 0.0 && *wavelength_y > 0.0) {
                bail!("key `terrain.wavelength_x/_y`: wavelengths must be positive");
            }
            AnalyticTerrain::SinusoidalHills {
                amplitude: *amplitude,
                wavelength_x: *wavelength_x,
                wavelength_y: *wavelength_y,
                phase_x: *phase_x,
                phase_y: *phase_y,
            }
        }
        TerrainConfig::GaussianBumps { bumps } => {
            if bumps.is_empty() {
                bail!("key `terrain.bumps`: at least one bump");
            }
            AnalyticTerrain::GaussianBumps(
                bumps
                    .iter()
                    .enumerate()
                    .map(|(i, b)| {
                        if !(b.width.is_finite() && b.width > 0.0) {
                            bail!(
                                "key `terrain.bumps[{i}].width`: must be positive, got {}",
                                b.width
                            );
                        }
                        Ok(GaussianBump {
                            amplitude: b.amplitude,
                            offset: b.offset,
                            width: b.width,
                            x0: b.x0,
                            y0: b.y0,
                        })
                    })
                    .collect::<Result<_>>()?,
            )
        }
    })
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

/// The 1-based line of `text` where `key` is assigned (`key = …`, also
/// inside inline tables) or opens a table (`[key]`).
fn line_of_key(text: &str, key: &str) -> Option<usize> {
    text.lines()
        .position(|l| {
            let l = l.trim_start();
            l.starts_with(&format!("[{key}]"))
                || l.split([',', '{'])
                    .any(|part| part.trim_start().split(['=', ' ']).next() == Some(key))
        })
        .map(|i| i + 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_round_trip_through_the_config() {
        for name in Scenario::NAMES {
            let s = Scenario::by_name(name).unwrap();
            let back = ScenarioConfig::from_scenario(&s).build(name).unwrap();
            assert_eq!(back, s, "{name}");
        }
    }

    #[test]
    fn overrides_apply_and_unknown_keys_are_named() {
        let base = ScenarioConfig::from_scenario(&Scenario::paper_trajectory());
        let c = base
            .with_overrides(
                None,
                &[
                    "mass=2.5".into(),
                    "kv=[1, 2, 3]".into(),
                    "reference.radius=4".into(),
                ],
            )
            .unwrap();
        assert_eq!(c.mass, 2.5);
        assert_eq!(c.kv, [1.0, 2.0, 3.0]);
        assert!(matches!(c.reference, ReferenceConfig::Circle { radius, .. } if radius == 4.0));
        let err = base
            .with_overrides(None, &["masss=2".into()])
            .unwrap_err()
            .to_string();
        assert!(err.contains("masss"), "{err}");
        let err = base
            .with_overrides(None, &["mass=\"heavy\"".into()])
            .unwrap_err()
            .to_string();
        assert!(err.contains("mass"), "{err}");
        let err = base
            .with_overrides(None, &["mass=-1".into()])
            .unwrap()
            .build("x")
            .unwrap_err()
            .to_string();
        assert!(err.contains("`mass`"), "{err}");
    }

    #[test]
    fn a_rotor_geometry_without_full_rank_is_refused() {
        let base = ScenarioConfig::from_scenario(&Scenario::paper_trajectory());
        let err = base
            .with_overrides(None, &["rotor_tilt_deg=0".into()])
            .unwrap()
            .build("x")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("rotor_tilt_deg") && err.contains("rank"),
            "{err}"
        );
        let err = base
            .with_overrides(None, &["thrust_max=-1".into()])
            .unwrap()
            .build("x")
            .unwrap_err()
            .to_string();
        assert!(err.contains("thrust_max"), "{err}");
    }

    #[test]
    fn a_parameter_file_with_a_typo_names_the_file_and_key() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.toml");
        std::fs::write(&path, "mass = 1.5\nradiuss = 0.3\n").unwrap();
        let base = ScenarioConfig::from_scenario(&Scenario::paper_angular_velocity());
        let err = base
            .with_overrides(Some(&path), &[])
            .unwrap_err()
            .to_string();
        assert!(err.contains("p.toml") && err.contains("radiuss"), "{err}");
        std::fs::write(&path, "mass = \n").unwrap();
        let err = base
            .with_overrides(Some(&path), &[])
            .unwrap_err()
            .to_string();
        assert!(err.contains("p.toml") && err.contains("line 1"), "{err}");
    }
}
