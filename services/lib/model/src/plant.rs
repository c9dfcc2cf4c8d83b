//! The simulated plant (MODEL.md, "Simulation of the plant").
//!
//! State: contact point (x_C, y_C), orientation q, angular velocity ω
//! (inertial) and the bookkeeping spin ψ (ψ̇ = n·ω), plus three auxiliary
//! states a caller may integrate alongside (a controller's ∫e in continuous
//! mode). z_C = h(x_C, y_C) exactly, so the contact cannot drift at position
//! level. Fixed-step RK4; q renormalised after every step.
//!
//! The input is the generalized force in angular-velocity coordinates,
//! τ = Bᵀ g_p (N·m), supplied per RK4 stage by a closure: a constant for a
//! zero-order hold, the control law itself for the continuous case.
//!
//! ```
//! use nalgebra::{UnitQuaternion, Vector2, Vector3};
//! use rollo_model::dynamics::Body;
//! use rollo_model::plant::{Plant, PlantState};
//! use rollo_model::terrain::AnalyticTerrain;
//! let state = PlantState {
//!     contact: Vector2::new(0.0, 0.0),
//!     q: UnitQuaternion::identity(),
//!     omega: Vector3::new(0.0, 4.0, 0.0),
//!     psi: 0.0,
//! };
//! let mut plant = Plant::new(Body::paper_default(), AnalyticTerrain::Plane { height: 0.0 }, state, 1e-4);
//! plant.advance_held(0.1, &Vector3::zeros()).unwrap();
//! // Rolling about +y on a plane moves the contact along +x at R ω (drag slows it a little).
//! assert!((plant.state.contact.x - 0.1).abs() < 1e-3);
//! ```

use nalgebra::{Quaternion, SVector, UnitQuaternion, Vector2, Vector3};

use crate::dynamics::{Body, Coordinates, Terms};
use crate::geometry::{ContactGeometry, GeometryError};
use crate::terrain::{Terrain, TerrainError};

/// Default margin of the concavity check: refuse where 1 − Rκ ≤ 0.05.
pub const DEFAULT_CONCAVITY_MARGIN: f64 = 0.05;

/// The plant's state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantState {
    /// Contact point [x_C, y_C] (m, inertial).
    pub contact: Vector2<f64>,
    /// Orientation, body to inertial.
    pub q: UnitQuaternion<f64>,
    /// Angular velocity ω (rad/s, inertial).
    pub omega: Vector3<f64>,
    /// Spin about the normal ψ = ∫ n·ω dt (rad).
    pub psi: f64,
}

/// Why the plant cannot go on.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum PlantError {
    /// The terrain gave no jet.
    #[error(transparent)]
    Terrain(#[from] TerrainError),
    /// The geometry is not one of single-point rolling.
    #[error(transparent)]
    Geometry(#[from] GeometryError),
    /// The reduced mass matrix is not positive definite.
    #[error("reduced mass matrix not positive definite at t = {t} s")]
    SingularMass {
        /// Time (s).
        t: f64,
    },
    /// The state became non-finite.
    #[error("state became non-finite at t = {t} s")]
    NonFinite {
        /// Time (s).
        t: f64,
    },
}

/// What the input closure sees at each RK4 stage.
#[derive(Debug, Clone, Copy)]
pub struct Stage<'a> {
    /// Stage time (s).
    pub t: f64,
    /// Stage state (q normalised).
    pub state: &'a PlantState,
    /// Stage value of the auxiliary states.
    pub aux: &'a Vector3<f64>,
    /// Contact geometry at the stage state.
    pub geom: &'a ContactGeometry,
    /// Newton–Euler terms at the stage state.
    pub terms: &'a Terms,
}

/// What the input closure returns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StageInput {
    /// τ = Bᵀ g_p (N·m), angular-velocity coordinates.
    pub generalized_force: Vector3<f64>,
    /// Rate of the auxiliary states.
    pub aux_rate: Vector3<f64>,
}

type Packed = SVector<f64, 13>;

/// An ideal IMU's reading at the centre (see [`Plant::ideal_imu`]).
#[derive(Debug, Clone, Copy)]
pub struct ImuReading {
    /// Angular velocity (rad/s, body).
    pub gyro: Vector3<f64>,
    /// Specific force Rᵀ(a_P − g⃗) (m/s², body).
    pub specific_force: Vector3<f64>,
    /// Acceleration of the centre a_P (m/s², inertial).
    pub accel: Vector3<f64>,
    /// The contact geometry of the state.
    pub geometry: ContactGeometry,
    /// The Newton–Euler terms of the state.
    pub terms: Terms,
}

/// The plant: body, terrain, state and integration step.
#[derive(Debug, Clone)]
pub struct Plant<T> {
    /// The sphere.
    pub body: Body,
    /// The terrain.
    pub terrain: T,
    /// Margin of the concavity check (dimensionless).
    pub concavity_margin: f64,
    /// Largest RK4 step (s).
    pub max_step: f64,
    /// Current state.
    pub state: PlantState,
    /// Auxiliary states integrated alongside.
    pub aux: Vector3<f64>,
    /// Current time (s).
    pub t: f64,
}

impl<T: Terrain> Plant<T> {
    /// A plant at t = 0 in `state`, integrating with steps of at most `max_step` (s).
    pub fn new(body: Body, terrain: T, state: PlantState, max_step: f64) -> Self {
        Self {
            body,
            terrain,
            concavity_margin: DEFAULT_CONCAVITY_MARGIN,
            max_step,
            state,
            aux: Vector3::zeros(),
            t: 0.0,
        }
    }

    /// Geometry and Newton–Euler terms at a state.
    pub fn evaluate(&self, s: &PlantState) -> Result<(ContactGeometry, Terms), PlantError> {
        let jet = self.terrain.jet(s.contact.x, s.contact.y)?;
        let geom = ContactGeometry::new(
            s.contact.x,
            s.contact.y,
            &jet,
            self.body.radius,
            self.concavity_margin,
        )?;
        let terms = self.body.terms(&geom, &s.q, &s.omega);
        Ok((geom, terms))
    }

    /// What an ideal IMU at the centre reads now under generalized force τ
    /// (angular-velocity coordinates, held), with the quantities it came from.
    pub fn ideal_imu(&self, tau: &Vector3<f64>) -> Result<ImuReading, PlantError> {
        let s = self.state;
        let (geometry, terms) = self.evaluate(&s)?;
        let omega_dot = self.angular_acceleration(&geometry, &terms, tau, self.t)?;
        let red = self
            .body
            .reduced(&geometry, &terms, Coordinates::AngularVelocity, &s.omega);
        let accel: Vector3<f64> = red.velocity_rate(&omega_dot).fixed_rows::<3>(0).into();
        let inv = s.q.inverse();
        Ok(ImuReading {
            gyro: inv * s.omega,
            specific_force: inv * (accel - Vector3::new(0.0, 0.0, -self.body.gravity)),
            accel,
            geometry,
            terms,
        })
    }

    /// ω̇ (rad/s², inertial) at a state under generalized force τ (eq 14).
    pub fn angular_acceleration(
        &self,
        geom: &ContactGeometry,
        terms: &Terms,
        tau: &Vector3<f64>,
        t: f64,
    ) -> Result<Vector3<f64>, PlantError> {
        let red = self
            .body
            .reduced(geom, terms, Coordinates::AngularVelocity, &terms.omega);
        red.acceleration(tau).ok_or(PlantError::SingularMass { t })
    }

    /// Total mechanical energy ½m|ṙ_P|² + ½ωᵀJω + m g z_P (J).
    pub fn energy(&self, s: &PlantState) -> Result<f64, PlantError> {
        let (geom, terms) = self.evaluate(s)?;
        let v = terms.centre_velocity;
        Ok(0.5 * self.body.mass * v.norm_squared()
            + 0.5 * s.omega.dot(&(terms.inertia * s.omega))
            + self.body.mass * self.body.gravity * geom.centre().z)
    }

    fn rate<F>(&self, t: f64, x: &Packed, input: &mut F) -> Result<Packed, PlantError>
    where
        F: FnMut(&Stage<'_>) -> Result<StageInput, PlantError>,
    {
        let (s, aux) = unpack(x);
        let (geom, terms) = self.evaluate(&s)?;
        let inp = input(&Stage {
            t,
            state: &s,
            aux: &aux,
            geom: &geom,
            terms: &terms,
        })?;
        let omega_dot = self.angular_acceleration(&geom, &terms, &inp.generalized_force, t)?;
        let q_raw = Quaternion::new(x[2], x[3], x[4], x[5]);
        let q_dot = Quaternion::from_imag(s.omega) * q_raw * 0.5;
        let v = terms.contact_velocity;
        let mut d = Packed::zeros();
        d[0] = v.x;
        d[1] = v.y;
        d[2] = q_dot.w;
        d[3] = q_dot.i;
        d[4] = q_dot.j;
        d[5] = q_dot.k;
        d.fixed_rows_mut::<3>(6).copy_from(&omega_dot);
        d[9] = geom.n.dot(&s.omega);
        d.fixed_rows_mut::<3>(10).copy_from(&inp.aux_rate);
        Ok(d)
    }

    /// One classical RK4 step of `h` (s).
    fn rk4<F>(&mut self, h: f64, input: &mut F) -> Result<(), PlantError>
    where
        F: FnMut(&Stage<'_>) -> Result<StageInput, PlantError>,
    {
        let x = pack(&self.state, &self.aux);
        let t = self.t;
        let k1 = self.rate(t, &x, input)?;
        let k2 = self.rate(t + 0.5 * h, &(x + k1 * (0.5 * h)), input)?;
        let k3 = self.rate(t + 0.5 * h, &(x + k2 * (0.5 * h)), input)?;
        let k4 = self.rate(t + h, &(x + k3 * h), input)?;
        let next = x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
        if !next.iter().all(|v| v.is_finite()) {
            return Err(PlantError::NonFinite { t: t + h });
        }
        let (s, aux) = unpack(&next);
        self.state = s;
        self.aux = aux;
        self.t = t + h;
        Ok(())
    }

    /// Advances to time `t_end` (s) in equal RK4 steps of at most `max_step`,
    /// asking `input` for the generalized force at every stage. The clock
    /// lands exactly on `t_end`.
    pub fn advance_to<F>(&mut self, t_end: f64, mut input: F) -> Result<(), PlantError>
    where
        F: FnMut(&Stage<'_>) -> Result<StageInput, PlantError>,
    {
        let duration = t_end - self.t;
        if duration <= 0.0 {
            return Ok(());
        }
        let steps = (duration / self.max_step - 1e-9).ceil().max(1.0) as usize;
        let h = duration / steps as f64;
        for _ in 0..steps {
            self.rk4(h, &mut input)?;
        }
        self.t = t_end;
        Ok(())
    }

    /// Advances by `duration` (s) holding the generalized force τ (N·m,
    /// angular-velocity coordinates) constant: the zero-order hold.
    pub fn advance_held(&mut self, duration: f64, tau: &Vector3<f64>) -> Result<(), PlantError> {
        self.advance_held_to(self.t + duration, tau)
    }

    /// As [`Plant::advance_held`], to the absolute time `t_end` (s), so a
    /// caller on a k·period grid accumulates no round-off in the clock.
    pub fn advance_held_to(&mut self, t_end: f64, tau: &Vector3<f64>) -> Result<(), PlantError> {
        let held = StageInput {
            generalized_force: *tau,
            aux_rate: Vector3::zeros(),
        };
        self.advance_to(t_end, |_| Ok(held))
    }
}

impl PlantState {
    /// The state at contact `contact` (m) with orientation `q` whose motion is
    /// given in contact-point coordinates: ṙ_m (m/s) and ψ̇ (rad/s); ω = T θ̇_t.
    pub fn from_contact_velocity(
        geom: &ContactGeometry,
        q: UnitQuaternion<f64>,
        contact_velocity: Vector2<f64>,
        psi_dot: f64,
        psi: f64,
    ) -> Self {
        let omega = geom.omega_from_theta_dot()
            * Vector3::new(contact_velocity.x, contact_velocity.y, psi_dot);
        Self {
            contact: Vector2::new(geom.contact.x, geom.contact.y),
            q,
            omega,
            psi,
        }
    }
}

fn pack(s: &PlantState, aux: &Vector3<f64>) -> Packed {
    let q = s.q.quaternion();
    let mut x = Packed::zeros();
    x[0] = s.contact.x;
    x[1] = s.contact.y;
    x[2] = q.w;
    x[3] = q.i;
    x[4] = q.j;
    x[5] = q.k;
    x.fixed_rows_mut::<3>(6).copy_from(&s.omega);
    x[9] = s.psi;
    x.fixed_rows_mut::<3>(10).copy_from(aux);
    x
}

fn unpack(x: &Packed) -> (PlantState, Vector3<f64>) {
    let q = UnitQuaternion::new_normalize(Quaternion::new(x[2], x[3], x[4], x[5]));
    (
        PlantState {
            contact: Vector2::new(x[0], x[1]),
            q,
            omega: Vector3::new(x[6], x[7], x[8]),
            psi: x[9],
        },
        Vector3::new(x[10], x[11], x[12]),
    )
}
