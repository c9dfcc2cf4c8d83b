//! Bounded allocation: thrusts within [f_min, f_max] for a requested
//! generalized force, in two prioritised stages (sequential least squares in
//! the style of Härkegård's active-set allocators and Paparazzi's
//! `wls_alloc`):
//!
//! 1. **motion**: minimise |W(Gᵀ A f − τ)|² subject to the bounds, with
//!    minimum-norm least-squares steps on the free thrusts. Where τ is
//!    reachable the residual is zero.
//! 2. **thrust and contact**: keep the achieved τ_a = Gᵀ A f₁ exactly and
//!    minimise |f − f_ref|² subject to the bounds and, where the remaining
//!    freedom allows, the contact conditions: normal force λ·n ≥ margin and
//!    the tangential force inside an 8-face pyramid inscribed in the friction
//!    cone of μ. Contact conditions the motion leaves unreachable are pursued
//!    as penalties and reported.
//!
//! Each stage is a primal active-set method on fixed-size matrices: no
//! allocation, a hard iteration cap, and at the cap the current iterate,
//! which is always feasible for the bounds, is the answer. The solver is
//! warm-started from the previous solution.
//!
//! ```
//! use nalgebra::{UnitQuaternion, Vector3, Vector6};
//! use rollo_model::allocation::RotorGeometry;
//! use rollo_model::allocation::bounded::{Allocator, AllocatorSettings, ContactModel};
//! use rollo_model::geometry::ContactGeometry;
//! use rollo_model::terrain::{AnalyticTerrain, Terrain};
//! let rotors = RotorGeometry::hexacopter_default();
//! let jet = AnalyticTerrain::Plane { height: 0.0 }.jet(0.0, 0.0).unwrap();
//! let g = ContactGeometry::new(0.0, 0.0, &jet, 0.25, 0.05).unwrap().b();
//! let mut alloc = Allocator::new(rotors, AllocatorSettings::default());
//! let tau = Vector3::new(0.2, -0.1, 0.05);
//! let out = alloc.solve(&g, &UnitQuaternion::identity(), &tau, None);
//! assert!(out.residual.norm() < 1e-9);
//! assert!(out.thrusts.iter().all(|f| (0.0..=6.0).contains(f)));
//! ```

use nalgebra::{
    Matrix3, Matrix3x6, Matrix6, Matrix6x3, SMatrix, SVector, UnitQuaternion, Vector3, Vector6,
};

use super::RotorGeometry;

const N: usize = 6;
/// 3 equalities + 12 bounds + 1 normal-force row + 8 friction rows.
const MAX_ROWS: usize = 24;
const FRICTION_FACES: usize = 8;

/// Settings of the bounded allocator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AllocatorSettings {
    /// Priority weights of the three components of τ in stage 1 (dimensionless).
    pub weights: Vector3<f64>,
    /// Preferred thrusts f_ref (N).
    pub preferred: Vector6<f64>,
    /// Iteration cap of each stage.
    pub max_iterations: u32,
    /// Keep λ·n at least this (N).
    pub normal_force_margin: f64,
    /// Friction coefficient μ of the contact.
    pub friction: f64,
    /// The pyramid is inscribed in the cone of μ − this (dimensionless):
    /// a margin on μ as `normal_force_margin` is on λ·n, so that an error
    /// in the model's mass or in μ itself does not become slip. The slip
    /// flag is still against μ.
    pub friction_margin: f64,
    /// With rotors that lag their commands (a nominal response given): ask
    /// of the command what the rotors will produce this long after it (s);
    /// 0: ask it of the command itself ([`Allocator::solve_at`]).
    pub rotor_lead_s: f64,
    /// Enforce the contact conditions (when a contact model is given).
    pub contact_constraints: bool,
    /// Keep the contact before the motion: stage 1 minimises the motion's
    /// residual with the contact conditions as hard constraints (where the
    /// thrusts at their lower bound keep them), so a saturated command gives
    /// way on τ rather than lift the sphere or make it slip. Off: the
    /// motion first, the contact with what is left (the contact conditions
    /// the motion breaks are reported).
    pub contact_first: bool,
}

impl Default for AllocatorSettings {
    fn default() -> Self {
        Self {
            weights: Vector3::repeat(1.0),
            preferred: Vector6::zeros(),
            max_iterations: 30,
            normal_force_margin: 0.5,
            friction: 0.8,
            friction_margin: 0.0,
            rotor_lead_s: 0.0,
            contact_constraints: true,
            contact_first: true,
        }
    }
}

/// What the allocator knows of the contact: λ = λ₀ + C (Gᵀ A f − τ) − f_p,
/// with λ₀ the contact force the requested motion implies without rotors
/// (m r̈_P − w − f_d), C = ∂λ/∂τ (the motion that a τ not fully produced
/// gives instead), and f_p the rotors' force.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactModel {
    /// λ₀ (N, inertial).
    pub force_without_rotors: Vector3<f64>,
    /// Unit normal n at the contact (inertial).
    pub normal: Vector3<f64>,
    /// C = ∂λ/∂τ (N per unit of τ); zero: λ as if τ were produced.
    pub force_per_generalized_force: Matrix3<f64>,
}

/// The result of one allocation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Allocation {
    /// Thrusts (N), within the bounds.
    pub thrusts: Vector6<f64>,
    /// τ − Gᵀ A f: what was not produced.
    pub residual: Vector3<f64>,
    /// Bit i set: rotor i at its lower bound.
    pub at_lower: u32,
    /// Bit i set: rotor i at its upper bound.
    pub at_upper: u32,
    /// Active-set iterations used (both stages).
    pub iterations: u32,
    /// True if a stage stopped at the iteration cap.
    pub capped: bool,
    /// Predicted normal force λ·n (N), if a contact model was given.
    pub normal_force: f64,
    /// Predicted tangential force |λ_t| (N).
    pub tangential_force: f64,
    /// The normal-force margin could not be kept.
    pub normal_force_low: bool,
    /// The friction pyramid could not be kept (risk of slip).
    pub slip_risk: bool,
}

impl Allocation {
    /// True when τ was not fully produced (beyond 1e-9 relative).
    pub fn saturated(&self, tau: &Vector3<f64>) -> bool {
        self.residual.norm() > 1e-9 * (1.0 + tau.norm())
    }
}

/// Linear constraints: rows [0, n_eq) are equalities a·u = b, the rest a·u ≤ b.
#[derive(Clone, Copy)]
struct Rows {
    a: SMatrix<f64, MAX_ROWS, N>,
    b: SVector<f64, MAX_ROWS>,
    n_eq: usize,
    n: usize,
}

impl Rows {
    fn new() -> Self {
        Self {
            a: SMatrix::zeros(),
            b: SVector::zeros(),
            n_eq: 0,
            n: 0,
        }
    }

    fn push(&mut self, a: &Vector6<f64>, b: f64) {
        if self.n < MAX_ROWS {
            self.a.set_row(self.n, &a.transpose());
            self.b[self.n] = b;
            self.n += 1;
        }
    }

    fn value(&self, i: usize, u: &Vector6<f64>) -> f64 {
        (self.a.row(i) * u)[0]
    }
}

/// min ½ uᵀHu − cᵀu s.t. `rows`, from the feasible `u`; primal active set.
/// Returns (u, iterations, converged, working-set mask).
fn active_set(
    h: &Matrix6<f64>,
    c: &Vector6<f64>,
    rows: &Rows,
    mut u: Vector6<f64>,
    max_iter: u32,
) -> (Vector6<f64>, u32, bool, u32) {
    let Some(chol) = h.cholesky() else {
        return (u, 0, false, 0);
    };
    let h_inv = chol.inverse();
    // Working set: the equalities, plus inequalities added as they block.
    let mut work: u32 = (1u32 << rows.n_eq) - 1;
    let tol = 1e-12;
    for iter in 0..max_iter {
        // K: a linearly independent subset of the working rows (equalities
        // first), padded with zeros to 6. Dependent rows add no constraint
        // on the step; their multipliers are taken as zero.
        let mut k = Matrix6::zeros();
        let mut basis = Matrix6::zeros();
        let mut idx = [usize::MAX; N];
        let mut nk = 0;
        for i in 0..rows.n {
            if work & (1 << i) == 0 || nk == N {
                continue;
            }
            let row: Vector6<f64> = rows.a.row(i).transpose();
            let mut r = row;
            for j in 0..nk {
                let bj: Vector6<f64> = basis.row(j).transpose();
                r -= bj * bj.dot(&r);
            }
            if r.norm() > 1e-7 * row.norm().max(1e-300) {
                basis.set_row(nk, &r.normalize().transpose());
                k.set_row(nk, &row.transpose());
                idx[nk] = i;
                nk += 1;
            }
        }
        let g = h * u - c;
        // p = −H⁻¹(g + Kᵀλ), K p = 0  ⇒  (K H⁻¹ Kᵀ) λ = −K H⁻¹ g.
        let mut s = k * h_inv * k.transpose();
        let rhs = -(k * (h_inv * g));
        // The rows of K are independent (by construction), so its leading
        // nk×nk block is positive definite: pad the rest with the identity
        // and use Cholesky; the SVD only if rounding says otherwise.
        for j in nk..N {
            s[(j, j)] = 1.0;
        }
        let lambda = match s.cholesky() {
            Some(c) => c.solve(&rhs),
            None => pseudo_solve(&s, &rhs),
        };
        let mut p = -(h_inv * (g + k.transpose() * lambda));
        // Project onto the null space of the working rows (orthonormal
        // basis): the step keeps them exactly, whatever the solve's rounding.
        for j in 0..nk {
            let bj: Vector6<f64> = basis.row(j).transpose();
            p -= bj * bj.dot(&p);
        }
        if p.norm() <= 1e-12 * (1.0 + u.norm()) {
            // Stationary on the working set: check the inequality multipliers.
            let mut worst = (0.0, usize::MAX);
            for (j, &i) in idx.iter().enumerate().take(nk) {
                if i >= rows.n_eq && lambda[j] < worst.0 {
                    worst = (lambda[j], i);
                }
            }
            if worst.1 == usize::MAX || worst.0 > -1e-10 {
                return (u, iter + 1, true, work);
            }
            work &= !(1 << worst.1);
            continue;
        }
        // Longest step toward u + p that keeps every inequality.
        let mut alpha = 1.0;
        let mut blocking = usize::MAX;
        for i in rows.n_eq..rows.n {
            if work & (1 << i) != 0 {
                continue;
            }
            let ap = (rows.a.row(i) * p)[0];
            if ap > tol {
                let slack = rows.b[i] - rows.value(i, &u);
                let a = (slack / ap).max(0.0);
                if a < alpha {
                    alpha = a;
                    blocking = i;
                }
            }
        }
        u += alpha * p;
        if blocking != usize::MAX {
            work |= 1 << blocking;
        }
    }
    (u, max_iter, false, work)
}

/// min ½|W(B u − v)|² s.t. lo ≤ u ≤ hi from the feasible `u`: a primal
/// active set whose steps are minimum-norm least-squares steps on the free
/// thrusts (SVD pseudo-inverse, well conditioned whatever the rank).
/// Returns (u, iterations, converged).
fn bounded_least_squares(
    wb: &Matrix3x6<f64>,
    wv: &Vector3<f64>,
    lo: f64,
    hi: f64,
    mut u: Vector6<f64>,
    max_iter: u32,
) -> (Vector6<f64>, u32, bool) {
    let mut fixed: u32 = 0;
    for i in 0..N {
        if u[i] <= lo || u[i] >= hi {
            fixed |= 1 << i;
        }
    }
    let scale = wb.amax().max(1e-300);
    for iter in 0..max_iter {
        let r = wv - wb * u;
        let mut bf = *wb;
        for i in 0..N {
            if fixed & (1 << i) != 0 {
                bf.set_column(i, &Vector3::zeros());
            }
        }
        // Minimum-norm step: Bfᵀ(Bf Bfᵀ)⁻¹ r when the free thrusts span all
        // three directions (Cholesky), the SVD pseudo-inverse when they do not.
        let bbt = bf * bf.transpose();
        let full_rank = bbt.determinant() > 1e-10 * scale.powi(6);
        let mut p = match (full_rank, bbt.cholesky()) {
            (true, Some(c)) => bf.transpose() * c.solve(&r),
            _ => match bf.pseudo_inverse(1e-12 * scale) {
                Ok(pinv) => pinv * r,
                Err(_) => Vector6::zeros(),
            },
        };
        for i in 0..N {
            if fixed & (1 << i) != 0 {
                p[i] = 0.0; // a fixed thrust stays exactly on its bound
            }
        }
        if p.norm() <= 1e-13 * (1.0 + u.norm()) {
            // No progress on the free set: free a bound whose gradient points inward.
            let g = -(wb.transpose() * r);
            let tol = 1e-12 * scale * (1.0 + r.norm());
            let mut worst = (tol, usize::MAX);
            for i in 0..N {
                if fixed & (1 << i) == 0 {
                    continue;
                }
                let at_lower = (u[i] - lo).abs() <= (u[i] - hi).abs();
                let pull = if at_lower { -g[i] } else { g[i] };
                if pull > worst.0 {
                    worst = (pull, i);
                }
            }
            if worst.1 == usize::MAX {
                return (u, iter + 1, true);
            }
            fixed &= !(1 << worst.1);
            continue;
        }
        let mut alpha = 1.0;
        let mut blocking = usize::MAX;
        for i in 0..N {
            if fixed & (1 << i) != 0 {
                continue;
            }
            let limit = if p[i] > 0.0 {
                (hi - u[i]) / p[i]
            } else if p[i] < 0.0 {
                (lo - u[i]) / p[i]
            } else {
                f64::INFINITY
            };
            if limit < alpha {
                alpha = limit.max(0.0);
                blocking = i;
            }
        }
        u += alpha * p;
        if blocking != usize::MAX {
            u[blocking] = if p[blocking] > 0.0 { hi } else { lo };
            fixed |= 1 << blocking;
        }
    }
    (u, max_iter, false)
}

/// Solves S x = r in the least-squares sense (S symmetric PSD, possibly singular).
fn pseudo_solve(s: &Matrix6<f64>, r: &Vector6<f64>) -> Vector6<f64> {
    let scale = s.amax().max(1e-300);
    let svd = s.svd(true, true);
    let eps = 1e-12 * scale;
    match svd.solve(r, eps) {
        Ok(x) => x,
        Err(_) => Vector6::zeros(),
    }
}

/// The bounded allocator with its warm start.
#[derive(Debug, Clone)]
pub struct Allocator {
    rotors: RotorGeometry,
    settings: AllocatorSettings,
    last: Option<Vector6<f64>>,
    /// The allocator's model of what the rotors produce ([`lead`]).
    produced: crate::allocation::response::RotorThrusts,
    /// Each rotor's thrust per unit of its command, as the allocator
    /// believes (dimensionless; 1 unless identified).
    gains: Vector6<f64>,
}

mod lead;

impl Allocator {
    /// An allocator for `rotors` with `settings`.
    pub fn new(rotors: RotorGeometry, settings: AllocatorSettings) -> Self {
        Self {
            rotors,
            settings,
            last: None,
            produced: crate::allocation::response::RotorThrusts::new(
                crate::allocation::response::RotorResponse::IDEAL,
            ),
            gains: Vector6::repeat(1.0),
        }
    }

    /// Allocates from now on for rotors whose thrust is `gains` times
    /// their command (dimensionless; an identification's estimate). The
    /// bounds stay on the commands.
    pub fn set_gains(&mut self, gains: &[f64; 6]) {
        self.gains = Vector6::from(*gains);
    }

    /// The rotors' inertial wrenches per unit command at `q`: the unit
    /// wrenches times the gains.
    fn wrenches(&self, q: &UnitQuaternion<f64>) -> Matrix6<f64> {
        self.rotors.inertial_unit_wrenches(q) * Matrix6::from_diagonal(&self.gains)
    }

    /// The settings.
    pub fn settings(&self) -> &AllocatorSettings {
        &self.settings
    }

    /// Forgets the warm start.
    pub fn reset(&mut self) {
        self.last = None;
    }

    /// Thrusts for τ = Gᵀ g_p with G (6×3) and orientation q, keeping the
    /// contact conditions of `contact` where the freedom allows.
    pub fn solve(
        &mut self,
        g: &Matrix6x3<f64>,
        q: &UnitQuaternion<f64>,
        tau: &Vector3<f64>,
        contact: Option<&ContactModel>,
    ) -> Allocation {
        self.solve_with(self.settings, g, q, tau, contact)
    }

    /// [`Allocator::solve`] under settings `s` for this solve alone.
    fn solve_with(
        &mut self,
        s: AllocatorSettings,
        g: &Matrix6x3<f64>,
        q: &UnitQuaternion<f64>,
        tau: &Vector3<f64>,
        contact: Option<&ContactModel>,
    ) -> Allocation {
        let (lo, hi) = (self.rotors.thrust_min, self.rotors.thrust_max);
        let a_full = self.wrenches(q);
        let b: Matrix3x6<f64> = g.transpose() * a_full;
        let pref = s.preferred.map(|f| f.clamp(lo, hi));
        let mut bound_rows = Rows::new();
        for i in 0..N {
            let mut e = Vector6::zeros();
            e[i] = 1.0;
            bound_rows.push(&e, hi);
            bound_rows.push(&(-e), -lo);
        }
        let w = Matrix3::from_diagonal(&s.weights);
        let start = self.last.unwrap_or(pref).map(|f| f.clamp(lo, hi));
        let mut extra_iterations = 0;
        let p_force = a_full.fixed_view::<3, 6>(0, 0).into_owned();
        // The contact rows, on λ(f) = λc + L f with λc = λ₀ − Cτ, L = C b − P.
        let mut contact_rows = Rows::new();
        if let (Some(cm), true) = (contact, s.contact_constraints) {
            let lambda_c = cm.force_without_rotors - cm.force_per_generalized_force * tau;
            let l = cm.force_per_generalized_force * b - p_force;
            // Normal: n·λ ≥ margin ⇔ −(Lᵀn)·f ≤ n·λc − margin.
            let n = cm.normal;
            contact_rows.push(
                &(-(l.transpose() * n)),
                n.dot(&lambda_c) - s.normal_force_margin,
            );
            // Friction: d_j·λ ≤ 0, d_j = t_j − μ'n ⇔ (Lᵀd_j)·f ≤ −d_j·λc.
            let t1 = n
                .cross(&Vector3::x())
                .try_normalize(1e-6)
                .unwrap_or_else(|| n.cross(&Vector3::y()).normalize());
            let t2 = n.cross(&t1);
            let mu = (s.friction - s.friction_margin).max(0.0)
                * (std::f64::consts::PI / FRICTION_FACES as f64).cos();
            for j in 0..FRICTION_FACES {
                let ang = std::f64::consts::TAU * j as f64 / FRICTION_FACES as f64;
                let d = t1 * ang.cos() + t2 * ang.sin() - mu * n;
                contact_rows.push(&(l.transpose() * d), -d.dot(&lambda_c));
            }
        }
        let keeps = |u: &Vector6<f64>| {
            (0..contact_rows.n).all(|i| contact_rows.value(i, u) <= contact_rows.b[i] + 1e-9)
        };
        // Stage 1 with the contact first: from thrusts that keep it (the
        // warm start, else all at the lower bound), the motion's weighted
        // residual with the bounds and the contact rows hard.
        let contact_start = (s.contact_first && contact_rows.n > 0)
            .then(|| [start, Vector6::repeat(lo)].into_iter().find(|u| keeps(u)))
            .flatten();
        let (mut u1, it1, ok1) = match contact_start {
            Some(u0) => {
                let wb = w * b;
                let eps = 1e-9 * (1.0 + wb.norm_squared());
                let h1 = wb.transpose() * wb + Matrix6::identity() * eps;
                let c1 = wb.transpose() * (w * tau) + pref * eps;
                let mut r1 = bound_rows;
                for i in 0..contact_rows.n {
                    r1.push(&contact_rows.a.row(i).transpose(), contact_rows.b[i]);
                }
                let (u, it, ok, _) = active_set(&h1, &c1, &r1, u0, s.max_iterations);
                (u, it, ok)
            }
            // Stage 1: the motion first.
            None => bounded_least_squares(&(w * b), &(w * tau), lo, hi, start, s.max_iterations),
        };
        let achieved = b * u1;
        // Stage 2: thrust, with the motion held and the contact kept.
        let mut rows = Rows::new();
        for i in 0..3 {
            rows.push(&b.row(i).transpose(), achieved[i]);
        }
        rows.n_eq = 3;
        for i in 0..bound_rows.n {
            rows.push(&bound_rows.a.row(i).transpose(), bound_rows.b[i]);
        }
        let mut h2 = Matrix6::identity();
        let mut c2 = pref;
        if contact_rows.n > 0 {
            // Contact rows the motion's solution already keeps are hard. For
            // the others, first look for thrusts that reach them (least
            // squares on their violation, the motion and bounds held), then
            // keep hard what was reached and pursue the rest as penalties.
            let violated =
                |u: &Vector6<f64>, i: usize| contact_rows.value(i, u) > contact_rows.b[i] + 1e-9;
            // Proximal iterations: each one shrinks the violation by ~10⁻⁶.
            for _ in 0..6 {
                if !(0..contact_rows.n).any(|i| violated(&u1, i)) {
                    break;
                }
                let mut hf = Matrix6::identity() * 1e-6;
                let mut cf = u1 * 1e-6;
                let mut hard = rows;
                for i in 0..contact_rows.n {
                    let row = contact_rows.a.row(i).transpose();
                    if violated(&u1, i) {
                        hf += row * row.transpose();
                        cf += row * contact_rows.b[i];
                    } else {
                        hard.push(&row, contact_rows.b[i]);
                    }
                }
                let (uf, itf, _, _) = active_set(&hf, &cf, &hard, u1, s.max_iterations);
                u1 = uf;
                extra_iterations += itf;
            }
            for i in 0..contact_rows.n {
                let row = contact_rows.a.row(i).transpose();
                let v = contact_rows.value(i, &u1);
                if v <= contact_rows.b[i] + 1e-7 {
                    rows.push(&row, contact_rows.b[i].max(v));
                } else {
                    let rho = 1e3;
                    h2 += rho * row * row.transpose();
                    c2 += rho * row * contact_rows.b[i];
                }
            }
        }
        let (u2, it2, ok2, _) = active_set(&h2, &c2, &rows, u1, s.max_iterations);
        let f = u2.map(|v| v.clamp(lo, hi));
        self.last = Some(f);
        let mut out = Allocation {
            thrusts: f,
            residual: tau - b * f,
            at_lower: 0,
            at_upper: 0,
            iterations: it1 + it2 + extra_iterations,
            capped: !(ok1 && ok2),
            normal_force: f64::NAN,
            tangential_force: f64::NAN,
            normal_force_low: false,
            slip_risk: false,
        };
        for i in 0..N {
            if f[i] <= lo + 1e-9 {
                out.at_lower |= 1 << i;
            }
            if f[i] >= hi - 1e-9 {
                out.at_upper |= 1 << i;
            }
        }
        if let Some(cm) = contact {
            let lambda = cm.force_without_rotors + cm.force_per_generalized_force * (b * f - tau)
                - p_force * f;
            let nf = lambda.dot(&cm.normal);
            out.normal_force = nf;
            out.tangential_force = (lambda - nf * cm.normal).norm();
            out.normal_force_low = nf < s.normal_force_margin - 1e-6;
            out.slip_risk = out.tangential_force > s.friction * nf.max(0.0) + 1e-6;
        }
        out
    }
}
