//! Online identification of the robot's mass, drag and rotor gains: the
//! Newton–Euler equation of eq 14 is linear in them, and a recursive least
//! squares with directional forgetting follows them while the robot runs.
//!
//! In angular-velocity coordinates, with M, g_n and the drag of the model
//! scaled by the parameters (mass scale s: m = s m₀; inertia scale j:
//! J = j J₀; drag scale d: f_d = d f_d₀; each rotor's thrust k_i times its
//! thrust f_i), and M, g_n split into their mass and inertia parts:
//!
//! s Bᵀ(M_m v̇ + g_m) + j Bᵀ(M_J v̇ + g_J) = d Bᵀ g_d₀ + Σ k_i f_i Bᵀ a_i,
//! v̇ = B ω̇ + Ḃ ω.
//!
//! Every term is known from the estimate (ω, ω̇, the contact's jet) and the
//! thrusts the rotors produce. The equation is homogeneous: a robot twice
//! as heavy, with twice the inertia and the drag and rotors twice as
//! strong moves the same, so only ratios can be told from motion. The
//! rotors' mean gain is therefore held at the calibration's, Σ k_i = 6, and
//! the identification finds each rotor's share of it and the mass, inertia
//! and drag relative to it.
//! The control law, the governor and the allocator scale alike, so the
//! convention changes nothing they do.
//!
//! A parameter is updated only from samples that excite it (its column of
//! the regression at least [`IdentificationSettings::excitation`]): a
//! robot at rest, whose accelerations are the estimator's noise, teaches
//! nothing and changes nothing. The forgetting acts only along the
//! directions a sample informs, so the covariance does not grow without
//! bound while nothing is excited. Estimates are clamped to their bands.

use nalgebra::{Matrix3x6, Matrix6, SMatrix, SVector, UnitQuaternion, Vector3, Vector6};

use crate::allocation::RotorGeometry;
use crate::dynamics::{Body, Coordinates};
use crate::geometry::ContactGeometry;

/// Parameters identified: mass scale, inertia scale, drag scale, five
/// rotor gains (the sixth is 6 minus their sum).
const N: usize = 8;

/// The first rotor gain's index in the parameter vector.
const GAINS: usize = 3;

/// The kind of parameter `j` of the vector: mass, inertia, drag, gain.
fn kind(j: usize) -> usize {
    j.min(GAINS)
}

/// The identified parameters, relative to the model's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Parameters {
    /// m / m₀ (dimensionless).
    pub mass_scale: f64,
    /// J / J₀ (dimensionless).
    pub inertia_scale: f64,
    /// The drag force over the model's (dimensionless).
    pub drag_scale: f64,
    /// Each rotor's thrust per unit of its thrust command (dimensionless);
    /// their sum is 6.
    pub rotor_gains: [f64; 6],
}

impl Parameters {
    /// The model's own: every scale and gain 1.
    pub const NOMINAL: Self = Self {
        mass_scale: 1.0,
        inertia_scale: 1.0,
        drag_scale: 1.0,
        rotor_gains: [1.0; 6],
    };

    /// `body` with these scales: mass, inertia and drag coefficient.
    pub fn scale(&self, body: &Body) -> Body {
        let mut b = *body;
        b.mass *= self.mass_scale;
        b.inertia_body *= self.inertia_scale;
        if let Some(d) = b.drag.as_mut() {
            d.coefficient *= self.drag_scale;
        }
        b
    }
}

/// How the identification runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IdentificationSettings {
    /// Forgetting factor per scalar equation, along the informed
    /// directions (dimensionless, (0, 1]; 1 forgets nothing). Each scalar
    /// equation forgets along its own direction, which the eight
    /// parameters share: at 0.995, three equations per sample, a mass
    /// change is followed with a time constant of about 500 samples
    /// (0.5 s at 1 kHz; the unit tests measure it).
    pub forgetting: f64,
    /// Standard deviation of the equation's residual (N·m): what the
    /// estimator's noise on ω̇ and the thrusts' uncertainty leave.
    pub residual_std: f64,
    /// Prior standard deviation of [mass scale, inertia scale, drag scale,
    /// gains].
    pub prior_std: [f64; 4],
    /// Smallest column of the regression (N·m per unit parameter) that
    /// counts as exciting [mass scale, inertia scale, drag scale, gains];
    /// set it above what the estimator's noise alone produces.
    pub excitation: [f64; 4],
    /// Bands of [mass scale, inertia scale, drag scale, gains]
    /// (dimensionless).
    pub bands: [(f64, f64); 4],
}

impl Default for IdentificationSettings {
    fn default() -> Self {
        Self {
            forgetting: 0.995,
            residual_std: 0.02,
            prior_std: [0.2, 0.2, 0.5, 0.1],
            excitation: [0.05, 0.01, 0.005, 0.05],
            bands: [(0.7, 1.3), (0.7, 1.3), (0.0, 3.0), (0.8, 1.2)],
        }
    }
}

/// One sample of the robot's motion and what drove it.
#[derive(Debug, Clone, Copy)]
pub struct Observation<'a> {
    /// The contact's geometry at the sample.
    pub geometry: &'a ContactGeometry,
    /// Orientation, body → inertial.
    pub q: UnitQuaternion<f64>,
    /// ω (rad/s, inertial).
    pub omega: Vector3<f64>,
    /// ω̇ (rad/s², inertial), from the estimator.
    pub omega_dot: Vector3<f64>,
    /// Each rotor's generalized force Bᵀ a_i f_i at the thrust f_i it
    /// produces, before its gain (N·m, one column a rotor;
    /// [`Identifier::rotor_forces`]). A window's observation holds their
    /// mean over the window: the rotors turn with the body within it.
    pub rotor_forces: Matrix3x6<f64>,
}

/// What became of an observation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// At least one parameter was updated.
    Updated,
    /// Nothing was excited: nothing changed.
    NotExcited,
    /// A value was not finite: refused, nothing changed.
    Refused,
}

/// Counts of the observations (count).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct IdentificationCounts {
    /// Observations that updated a parameter.
    pub updated: u64,
    /// Observations that excited nothing.
    pub not_excited: u64,
    /// Observations refused for a non-finite value.
    pub refused: u64,
    /// Updates that left a parameter at its band's edge.
    pub clamped: u64,
}

/// Recursive least squares on the Newton–Euler residual.
#[derive(Debug, Clone)]
pub struct Identifier {
    body: Body,
    rotors: RotorGeometry,
    settings: IdentificationSettings,
    /// [s, j, d, k₁ … k₅].
    x: SVector<f64, N>,
    p: SMatrix<f64, N, N>,
    counts: IdentificationCounts,
}

impl Identifier {
    /// Starts from the model's own parameters (`body`, `rotors`) with the
    /// settings' prior.
    pub fn new(body: Body, rotors: RotorGeometry, settings: IdentificationSettings) -> Self {
        let x = SVector::<f64, N>::repeat(1.0);
        let p = SMatrix::<f64, N, N>::from_diagonal(&SVector::from_fn(|j, _| {
            settings.prior_std[kind(j)].powi(2)
        }));
        Self {
            body,
            rotors,
            settings,
            x,
            p,
            counts: IdentificationCounts::default(),
        }
    }

    /// The current estimates.
    pub fn parameters(&self) -> Parameters {
        let mut gains = [0.0; 6];
        gains[..5].copy_from_slice(&self.x.as_slice()[GAINS..]);
        gains[5] = 6.0 - gains[..5].iter().sum::<f64>();
        Parameters {
            mass_scale: self.x[0],
            inertia_scale: self.x[1],
            drag_scale: self.x[2],
            rotor_gains: gains,
        }
    }

    /// The standard deviations of [mass scale, inertia scale, drag scale,
    /// k₁ … k₅].
    pub fn std(&self) -> [f64; N] {
        std::array::from_fn(|j| self.p[(j, j)].max(0.0).sqrt())
    }

    /// Each rotor's generalized force Bᵀ a_i f_i at `thrusts` (N, before
    /// the gains), at the contact `geometry` and orientation `q` (N·m).
    pub fn rotor_forces(
        &self,
        geometry: &ContactGeometry,
        q: &UnitQuaternion<f64>,
        thrusts: &Vector6<f64>,
    ) -> Matrix3x6<f64> {
        geometry.b().transpose()
            * self.rotors.inertial_unit_wrenches(q)
            * Matrix6::from_diagonal(thrusts)
    }

    /// What the observations did so far.
    pub fn counts(&self) -> IdentificationCounts {
        self.counts
    }

    /// The regression at an observation: y = H x, three equations.
    fn regression(&self, o: &Observation) -> (Vector3<f64>, SMatrix<f64, 3, N>) {
        // Each part of M v̇ + g_n alone: M and g_n are linear in m and J.
        let part = |body: Body| {
            let terms = body.terms(o.geometry, &o.q, &o.omega);
            body.reduced(o.geometry, &terms, Coordinates::AngularVelocity, &o.omega)
                .generalized_force(&o.omega_dot)
        };
        let phi_m = part(Body {
            drag: None,
            inertia_body: nalgebra::Matrix3::zeros(),
            ..self.body
        });
        let phi_j = part(Body {
            drag: None,
            mass: 0.0,
            ..self.body
        });
        let b_t = o.geometry.b().transpose();
        let v = self.body.radius * o.omega.cross(&o.geometry.n);
        let drag = self.body.drag.map_or_else(Vector3::zeros, |d| d.force(&v));
        let mut g_d = Vector6::zeros();
        g_d.fixed_rows_mut::<3>(0).copy_from(&drag);
        let phi_d = b_t * g_d;
        let phi = |i: usize| o.rotor_forces.column(i).into_owned();
        let phi_6 = phi(5);
        let mut h = SMatrix::<f64, 3, N>::zeros();
        h.set_column(0, &phi_m);
        h.set_column(1, &phi_j);
        h.set_column(2, &(-phi_d));
        for i in 0..5 {
            h.set_column(GAINS + i, &(phi_6 - phi(i)));
        }
        (6.0 * phi_6, h)
    }

    /// Takes one observation: updates the parameters it excites, clamps
    /// them to their bands.
    pub fn update(&mut self, o: &Observation) -> Outcome {
        let finite = o.q.coords.iter().all(|v| v.is_finite())
            && o.omega.iter().all(|v| v.is_finite())
            && o.omega_dot.iter().all(|v| v.is_finite())
            && o.rotor_forces.iter().all(|v| v.is_finite());
        if !finite {
            self.counts.refused += 1;
            return Outcome::Refused;
        }
        let (y, h) = self.regression(o);
        if !y.iter().chain(h.iter()).all(|v| v.is_finite()) {
            self.counts.refused += 1;
            return Outcome::Refused;
        }
        let excited: [bool; N] =
            std::array::from_fn(|j| h.column(j).norm() >= self.settings.excitation[kind(j)]);
        if !excited.iter().any(|&e| e) {
            self.counts.not_excited += 1;
            return Outcome::NotExcited;
        }
        let r = self.settings.residual_std.powi(2);
        for e in 0..3 {
            // Parameters not excited are held: their part of the equation
            // is taken as known.
            let mut row = SVector::<f64, N>::zeros();
            let mut target = y[e];
            for j in 0..N {
                if excited[j] {
                    row[j] = h[(e, j)];
                } else {
                    target -= h[(e, j)] * self.x[j];
                }
            }
            self.scalar_update(&row, target, r);
        }
        self.clamp();
        self.counts.updated += 1;
        Outcome::Updated
    }

    /// One scalar equation `target = rowᵀ x` with residual variance `r`,
    /// forgetting along `P row` only (directional forgetting).
    fn scalar_update(&mut self, row: &SVector<f64, N>, target: f64, r: f64) {
        let ph = self.p * row;
        let info = row.dot(&ph);
        if info <= 0.0 || !info.is_finite() {
            return;
        }
        let lambda = self.settings.forgetting;
        // Forget 1 − λ of the information along this direction only
        // (P⁻¹ − (1 − λ) row rowᵀ / rowᵀP row, by Sherman–Morrison), then
        // add the equation's.
        let p_bar = self.p + ph * ph.transpose() * ((1.0 - lambda) / (lambda * info));
        let pbh = p_bar * row;
        let gain = pbh / (r + row.dot(&pbh));
        let residual = target - row.dot(&self.x);
        self.x += gain * residual;
        self.p = p_bar - gain * pbh.transpose();
        self.p = 0.5 * (self.p + self.p.transpose());
    }

    /// Each estimate into its band; the sixth gain too, by moving the
    /// other five alike.
    fn clamp(&mut self) {
        let bands = self.settings.bands;
        let before = self.x;
        for j in 0..N {
            let (lo, hi) = bands[kind(j)];
            self.x[j] = self.x[j].clamp(lo, hi);
        }
        let kb = bands[GAINS];
        let k6 = 6.0 - self.x.rows(GAINS, 5).sum();
        let shift = (k6 - k6.clamp(kb.0, kb.1)) / 5.0;
        if shift != 0.0 {
            for j in GAINS..N {
                self.x[j] = (self.x[j] + shift).clamp(kb.0, kb.1);
            }
        }
        if self.x != before {
            self.counts.clamped += 1;
        }
    }
}

mod follow;
pub use follow::{FOLLOW_WINDOW, Follower};

#[cfg(test)]
mod tests;
