//! Terrains as height fields z = h(x, y) and their jets.
//!
//! A [`Jet`] holds h and all of its partial derivatives up to third order at
//! one point (MODEL.md, "Conventions"). Every analytic terrain here gives its
//! jet in closed form: no finite differences anywhere. The unit tests check
//! each closed form against forward-mode automatic differentiation
//! (`num-dual`).
//!
//! ```
//! use rollo_model::terrain::{AnalyticTerrain, Terrain};
//! let crater = AnalyticTerrain::paper_crater();
//! let jet = crater.jet(0.0, 0.0).unwrap();
//! assert!((jet.h + std::f64::consts::E).abs() < 1e-12);
//! assert!((jet.hxx - 2.0 * std::f64::consts::E).abs() < 1e-12);
//! ```

use std::f64::consts::TAU;

/// Height and partial derivatives of a height field at one point (m, and
/// m^(1-k) for a k-th derivative), inertial frame, z up.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Jet {
    /// Height h (m).
    pub h: f64,
    /// ∂h/∂x (dimensionless).
    pub hx: f64,
    /// ∂h/∂y (dimensionless).
    pub hy: f64,
    /// ∂²h/∂x² (1/m).
    pub hxx: f64,
    /// ∂²h/∂x∂y (1/m).
    pub hxy: f64,
    /// ∂²h/∂y² (1/m).
    pub hyy: f64,
    /// ∂³h/∂x³ (1/m²).
    pub hxxx: f64,
    /// ∂³h/∂x²∂y (1/m²).
    pub hxxy: f64,
    /// ∂³h/∂x∂y² (1/m²).
    pub hxyy: f64,
    /// ∂³h/∂y³ (1/m²).
    pub hyyy: f64,
}

impl Jet {
    /// The jet as an array in the order h, hx, hy, hxx, hxy, hyy, hxxx, hxxy, hxyy, hyyy.
    pub fn to_array(&self) -> [f64; 10] {
        [
            self.h, self.hx, self.hy, self.hxx, self.hxy, self.hyy, self.hxxx, self.hxxy,
            self.hxyy, self.hyyy,
        ]
    }

    /// The inverse of [`Jet::to_array`].
    pub fn from_array(a: [f64; 10]) -> Self {
        Self {
            h: a[0],
            hx: a[1],
            hy: a[2],
            hxx: a[3],
            hxy: a[4],
            hyy: a[5],
            hxxx: a[6],
            hxxy: a[7],
            hxyy: a[8],
            hyyy: a[9],
        }
    }

    /// True when every entry is finite.
    pub fn is_finite(&self) -> bool {
        self.to_array().iter().all(|v| v.is_finite())
    }

    /// The jet at (x + dx, y + dy) predicted by the cubic Taylor expansion of
    /// this one: exact for a cubic surface, and the fallback when a fresh jet
    /// is not available. The third derivatives are held.
    pub fn taylor(&self, dx: f64, dy: f64) -> Jet {
        let (dx2, dy2, dxy) = (dx * dx, dy * dy, dx * dy);
        Jet {
            h: self.h
                + self.hx * dx
                + self.hy * dy
                + 0.5 * (self.hxx * dx2 + 2.0 * self.hxy * dxy + self.hyy * dy2)
                + (self.hxxx * dx2 * dx
                    + 3.0 * self.hxxy * dx2 * dy
                    + 3.0 * self.hxyy * dx * dy2
                    + self.hyyy * dy2 * dy)
                    / 6.0,
            hx: self.hx
                + self.hxx * dx
                + self.hxy * dy
                + 0.5 * (self.hxxx * dx2 + 2.0 * self.hxxy * dxy + self.hxyy * dy2),
            hy: self.hy
                + self.hxy * dx
                + self.hyy * dy
                + 0.5 * (self.hxxy * dx2 + 2.0 * self.hxyy * dxy + self.hyyy * dy2),
            hxx: self.hxx + self.hxxx * dx + self.hxxy * dy,
            hxy: self.hxy + self.hxxy * dx + self.hxyy * dy,
            hyy: self.hyy + self.hxyy * dx + self.hyyy * dy,
            ..*self
        }
    }

    fn add_assign(&mut self, o: &Jet) {
        self.h += o.h;
        self.hx += o.hx;
        self.hy += o.hy;
        self.hxx += o.hxx;
        self.hxy += o.hxy;
        self.hyy += o.hyy;
        self.hxxx += o.hxxx;
        self.hxxy += o.hxxy;
        self.hxyy += o.hxyy;
        self.hyyy += o.hyyy;
    }
}

/// Why a terrain gave no jet.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum TerrainError {
    /// The point lies outside the terrain's domain.
    #[error(
        "point ({x:.4}, {y:.4}) m lies outside the terrain's domain [{x_min}, {x_max}] × [{y_min}, {y_max}] m"
    )]
    OutsideDomain {
        /// x of the query (m).
        x: f64,
        /// y of the query (m).
        y: f64,
        /// Domain lower x bound (m).
        x_min: f64,
        /// Domain upper x bound (m).
        x_max: f64,
        /// Domain lower y bound (m).
        y_min: f64,
        /// Domain upper y bound (m).
        y_max: f64,
    },
    /// The query point was not finite.
    #[error("query point ({x}, {y}) is not finite")]
    NonFinite {
        /// x of the query.
        x: f64,
        /// y of the query.
        y: f64,
    },
    /// A measured map has too few points near (x, y) to say anything there.
    #[error(
        "no data at ({x:.4}, {y:.4}) m: {points} points support the surface there, {needed} needed"
    )]
    NoData {
        /// x of the query (m).
        x: f64,
        /// y of the query (m).
        y: f64,
        /// Points in the support of the surface at the query.
        points: u32,
        /// Points needed.
        needed: u32,
    },
}

/// A height field with exact derivatives to third order.
pub trait Terrain {
    /// The jet at (x, y) in m, or why there is none. Never NaN on `Ok`.
    fn jet(&self, x: f64, y: f64) -> Result<Jet, TerrainError>;

    /// One standard deviation of the height at (x, y) (m): 0 for an exact
    /// (analytic) terrain, the fit's uncertainty for a measured one.
    fn height_std(&self, _x: f64, _y: f64) -> f64 {
        0.0
    }
}

/// A terrain seen from a translated frame: the robot's inertial frame
/// whose origin sits at `offset` in the terrain's own frame (a map's local
/// frame). The jet at (x, y) is the terrain's at (x + dx, y + dy), its
/// height less dz; the derivatives are the same. Errors give the point and
/// the domain in the translated frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Shifted<T> {
    /// The terrain, in its own frame.
    pub terrain: T,
    /// The translated frame's origin in the terrain's frame (m).
    pub offset: [f64; 3],
}

impl<T: Terrain> Terrain for Shifted<T> {
    fn jet(&self, x: f64, y: f64) -> Result<Jet, TerrainError> {
        let [dx, dy, dz] = self.offset;
        match self.terrain.jet(x + dx, y + dy) {
            Ok(mut j) => {
                j.h -= dz;
                Ok(j)
            }
            Err(TerrainError::OutsideDomain {
                x_min,
                x_max,
                y_min,
                y_max,
                ..
            }) => Err(TerrainError::OutsideDomain {
                x,
                y,
                x_min: x_min - dx,
                x_max: x_max - dx,
                y_min: y_min - dy,
                y_max: y_max - dy,
            }),
            Err(TerrainError::NonFinite { .. }) => Err(TerrainError::NonFinite { x, y }),
            Err(TerrainError::NoData { points, needed, .. }) => Err(TerrainError::NoData {
                x,
                y,
                points,
                needed,
            }),
        }
    }

    fn height_std(&self, x: f64, y: f64) -> f64 {
        self.terrain
            .height_std(x + self.offset[0], y + self.offset[1])
    }
}

/// Why a [`JetSource`] gave no jet.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum JetUnavailable {
    /// The terrain has none there.
    #[error(transparent)]
    Terrain(#[from] TerrainError),
    /// The terrain-map server answered with a status other than a jet.
    #[error("terrain-map server refused ({x}, {y}): status {status}")]
    Refused {
        /// x of the query (m).
        x: f64,
        /// y of the query (m).
        y: f64,
        /// The answer's status (`rollo_interfaces::terrain_status`).
        status: u32,
    },
    /// No answer came before the deadline.
    #[error("terrain-map server: no answer for ({x}, {y}) within {deadline_us} µs")]
    NoAnswer {
        /// x of the query (m).
        x: f64,
        /// y of the query (m).
        y: f64,
        /// The deadline (µs).
        deadline_us: u64,
    },
    /// The query could not be sent or its answer received.
    #[error("terrain-map server: {0}")]
    Transport(String),
}

/// Where an algorithm gets terrain jets from: a [`Terrain`] evaluated in
/// place, or a client of the terrain-map server (which may cache, expand
/// and wait, hence `&mut self`, and may fail for reasons a terrain has not).
pub trait JetSource {
    /// The jet at (x, y) (m, inertial).
    fn jet_at(&mut self, x: f64, y: f64) -> Result<Jet, JetUnavailable>;
}

impl<T: Terrain> JetSource for T {
    fn jet_at(&mut self, x: f64, y: f64) -> Result<Jet, JetUnavailable> {
        Ok(self.jet(x, y)?)
    }
}

impl<T: Terrain + ?Sized> Terrain for &T {
    fn jet(&self, x: f64, y: f64) -> Result<Jet, TerrainError> {
        (**self).jet(x, y)
    }

    fn height_std(&self, x: f64, y: f64) -> f64 {
        (**self).height_std(x, y)
    }
}

/// An isotropic Gaussian bump h = a · exp(c − ((x − x0)² + (y − y0)²) / w²).
///
/// With a < 0 it is a pit: the paper's crater is a = −1, c = 1, w = 1 m, and
/// its bowl (eq 31) is a = −6 m, c = 0.1, w = 10 m.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct GaussianBump {
    /// Amplitude a (m); the height at the centre is a·e^c.
    pub amplitude: f64,
    /// Exponent offset c (dimensionless).
    #[cfg_attr(feature = "serde", serde(default))]
    pub offset: f64,
    /// Width w (m): the height falls by e at distance w from the centre.
    pub width: f64,
    /// Centre x0 (m).
    #[cfg_attr(feature = "serde", serde(default))]
    pub x0: f64,
    /// Centre y0 (m).
    #[cfg_attr(feature = "serde", serde(default))]
    pub y0: f64,
}

impl GaussianBump {
    /// The closed-form jet. With g = a·exp(c − (u² + v²)/w²) and k = −2/w²,
    /// ∂g/∂x = k u g, ∂²g/∂x² = (k + k²u²) g, ∂³g/∂x³ = (3k²u + k³u³) g, and
    /// the mixed terms are products of the one-dimensional factors.
    pub fn jet(&self, x: f64, y: f64) -> Jet {
        let u = x - self.x0;
        let v = y - self.y0;
        let w2 = self.width * self.width;
        let k = -2.0 / w2;
        let g = self.amplitude * (self.offset - (u * u + v * v) / w2).exp();
        let (fu, fv) = (k * u, k * v); // first-derivative factors
        let (su, sv) = (k + fu * fu, k + fv * fv); // second-derivative factors
        let (tu, tv) = (3.0 * k * fu + fu * fu * fu, 3.0 * k * fv + fv * fv * fv);
        Jet {
            h: g,
            hx: fu * g,
            hy: fv * g,
            hxx: su * g,
            hxy: fu * fv * g,
            hyy: sv * g,
            hxxx: tu * g,
            hxxy: su * fv * g,
            hxyy: fu * sv * g,
            hyyy: tv * g,
        }
    }
}

/// A rectangular domain in the xy-plane (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Domain {
    /// Lower x bound (m).
    pub x_min: f64,
    /// Upper x bound (m).
    pub x_max: f64,
    /// Lower y bound (m).
    pub y_min: f64,
    /// Upper y bound (m).
    pub y_max: f64,
}

impl Domain {
    /// True when (x, y) lies inside or on the boundary.
    pub fn contains(&self, x: f64, y: f64) -> bool {
        x >= self.x_min && x <= self.x_max && y >= self.y_min && y <= self.y_max
    }
}

/// The analytic terrains of the model, each with its parameters. With the
/// `serde` feature, a table tagged by `kind` in kebab case
/// (`{ kind = "sinusoidal-hills", amplitude = 0.1, ... }`), unknown keys refused.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)
)]
pub enum AnalyticTerrain {
    /// h = height.
    Plane {
        /// Height (m).
        height: f64,
    },
    /// h = height + slope_x·x + slope_y·y.
    InclinedPlane {
        /// Height at the origin (m).
        height: f64,
        /// ∂h/∂x (dimensionless).
        slope_x: f64,
        /// ∂h/∂y (dimensionless).
        slope_y: f64,
    },
    /// h = amplitude · sin(2π x/λx + φx) · sin(2π y/λy + φy).
    SinusoidalHills {
        /// Amplitude (m).
        amplitude: f64,
        /// Wavelength along x, λx (m).
        wavelength_x: f64,
        /// Wavelength along y, λy (m).
        wavelength_y: f64,
        /// Phase along x, φx (rad).
        #[cfg_attr(feature = "serde", serde(default))]
        phase_x: f64,
        /// Phase along y, φy (rad).
        #[cfg_attr(feature = "serde", serde(default))]
        phase_y: f64,
    },
    /// A sum of Gaussian bumps (the paper's crater and bowl are single ones).
    GaussianBumps {
        /// The bumps.
        bumps: Vec<GaussianBump>,
    },
}

impl AnalyticTerrain {
    /// The paper's crater (§IV-A): h = −e^{1 − x² − y²}.
    pub fn paper_crater() -> Self {
        Self::GaussianBumps {
            bumps: vec![GaussianBump {
                amplitude: -1.0,
                offset: 1.0,
                width: 1.0,
                x0: 0.0,
                y0: 0.0,
            }],
        }
    }

    /// The paper's bowl (eq 31): h = −6 e^{0.1 − (x² + y²)/100}.
    pub fn paper_bowl() -> Self {
        Self::GaussianBumps {
            bumps: vec![GaussianBump {
                amplitude: -6.0,
                offset: 0.1,
                width: 10.0,
                x0: 0.0,
                y0: 0.0,
            }],
        }
    }
}

impl Terrain for AnalyticTerrain {
    fn jet(&self, x: f64, y: f64) -> Result<Jet, TerrainError> {
        if !(x.is_finite() && y.is_finite()) {
            return Err(TerrainError::NonFinite { x, y });
        }
        Ok(match self {
            Self::Plane { height } => Jet {
                h: *height,
                ..Jet::default()
            },
            Self::InclinedPlane {
                height,
                slope_x,
                slope_y,
            } => Jet {
                h: height + slope_x * x + slope_y * y,
                hx: *slope_x,
                hy: *slope_y,
                ..Jet::default()
            },
            Self::SinusoidalHills {
                amplitude: a,
                wavelength_x,
                wavelength_y,
                phase_x,
                phase_y,
            } => {
                let kx = TAU / wavelength_x;
                let ky = TAU / wavelength_y;
                let (sx, cx) = (kx * x + phase_x).sin_cos();
                let (sy, cy) = (ky * y + phase_y).sin_cos();
                Jet {
                    h: a * sx * sy,
                    hx: a * kx * cx * sy,
                    hy: a * ky * sx * cy,
                    hxx: -a * kx * kx * sx * sy,
                    hxy: a * kx * ky * cx * cy,
                    hyy: -a * ky * ky * sx * sy,
                    hxxx: -a * kx * kx * kx * cx * sy,
                    hxxy: -a * kx * kx * ky * sx * cy,
                    hxyy: -a * kx * ky * ky * cx * sy,
                    hyyy: -a * ky * ky * ky * sx * cy,
                }
            }
            Self::GaussianBumps { bumps } => {
                let mut jet = Jet::default();
                for b in bumps {
                    jet.add_assign(&b.jet(x, y));
                }
                jet
            }
        })
    }
}

/// A terrain restricted to a rectangular domain: outside it, the jet is
/// [`TerrainError::OutsideDomain`].
#[derive(Debug, Clone, PartialEq)]
pub struct Bounded<T> {
    /// The unbounded terrain.
    pub terrain: T,
    /// Where it is defined.
    pub domain: Domain,
}

impl<T: Terrain> Terrain for Bounded<T> {
    fn jet(&self, x: f64, y: f64) -> Result<Jet, TerrainError> {
        if !self.domain.contains(x, y) {
            let d = self.domain;
            return Err(TerrainError::OutsideDomain {
                x,
                y,
                x_min: d.x_min,
                x_max: d.x_max,
                y_min: d.y_min,
                y_max: d.y_max,
            });
        }
        self.terrain.jet(x, y)
    }
}

#[cfg(test)]
#[path = "terrain_tests.rs"]
mod tests;
