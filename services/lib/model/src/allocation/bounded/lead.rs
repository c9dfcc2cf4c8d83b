//! Allocation for rotors that lag their commands: the allocator keeps its
//! own model of what the rotors produce (the deployment's nominal response,
//! driven by its own commands) and asks, of the command u, for what the
//! rotors will produce `rotor_lead_s` from now,
//!
//! f(Δ) = a u + (1 − a) f_now,  a = 1 − e^{−Δ/T},
//!
//! rather than for u itself: the motion stage makes Gᵀ A f(Δ) = τ, and the
//! contact conditions hold for the force of f(Δ) — and with it for every
//! instant up to Δ, whose thrusts lie between f_now and f(Δ) (the contact
//! force is affine in the thrusts, the conditions convex). In the solver's
//! own terms that is the same problem in u with τ' = (τ − Gᵀ A b)/a,
//! λ₀' = (λ₀ − P b)/a and the normal-force margin over a (b = (1 − a)
//! f_now, P the rotors' force): the friction pyramid is homogeneous in λ.
//! The rotors then answer with an effective time constant a·T (≈ Δ for
//! Δ ≪ T) as far as their bounds allow. The rate limit is not predicted.

use super::*;
use crate::allocation::response::{RotorResponse, RotorThrusts};

impl Allocator {
    /// The same allocator for rotors whose thrusts follow `response` (the
    /// deployment's nominal one).
    pub fn with_response(mut self, response: RotorResponse) -> Self {
        self.produced = RotorThrusts::new(response);
        self
    }

    /// What the allocator's model of the rotors produces at `t` (s), from
    /// its own commands (N).
    pub fn produced_at(&self, t: f64) -> Vector6<f64> {
        self.produced.at(t)
    }

    /// The mean of what the allocator's model of the rotors produces over
    /// [`t`, `t + dt`] (s) under its last command (N).
    pub fn produced_mean_over(&self, t: f64, dt: f64) -> Vector6<f64> {
        self.produced.mean_over(t, dt)
    }

    /// [`Allocator::solve`] at time `t` (s): with a lagging response and a
    /// lead, for what the rotors will produce `rotor_lead_s` after `t`; the
    /// result's residual and contact force are those of f(Δ).
    pub fn solve_at(
        &mut self,
        t: f64,
        g: &Matrix6x3<f64>,
        q: &UnitQuaternion<f64>,
        tau: &Vector3<f64>,
        contact: Option<&ContactModel>,
    ) -> Allocation {
        let lag = self.produced.response.time_constant_s;
        let lead = self.settings.rotor_lead_s;
        if lag == 0.0 || lead <= 0.0 {
            let out = self.solve(g, q, tau, contact);
            self.produced.set(t, out.thrusts);
            return out;
        }
        let a = 1.0 - (-lead / lag).exp();
        let rest = self.produced.at(t) * (1.0 - a);
        let a_full = self.wrenches(q);
        let b: Matrix3x6<f64> = g.transpose() * a_full;
        let p_force = a_full.fixed_view::<3, 6>(0, 0).into_owned();
        let tau_u = (tau - b * rest) / a;
        let contact_u = contact.map(|cm| ContactModel {
            force_without_rotors: (cm.force_without_rotors - p_force * rest) / a,
            ..*cm
        });
        let settings_u = AllocatorSettings {
            normal_force_margin: self.settings.normal_force_margin / a,
            ..self.settings
        };
        let mut out = self.solve_with(settings_u, g, q, &tau_u, contact_u.as_ref());
        out.residual *= a;
        out.normal_force *= a;
        out.tangential_force *= a;
        self.produced.set(t, out.thrusts);
        out
    }
}
