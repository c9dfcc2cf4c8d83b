//! The governor's speed envelope along the path: sampled once from the
//! terrain's jets, then read at any path time (and as a band between two
//! samples).

use super::*;

impl Governor {
    /// Samples the speed envelope along the path from the terrain's jets
    /// (trajectory law only): over one period of a periodic path, else over
    /// `horizon` (s) or the path's end. Where the terrain gives no jet or no
    /// single contact, σ* = 0 there. Returns the number of samples.
    pub fn prepare<J: JetSource + ?Sized>(
        &mut self,
        jets: &mut J,
        concavity_margin: f64,
        horizon: f64,
    ) -> usize {
        let Law::Trajectory { reference, .. } = &self.law else {
            return 0;
        };
        let reference = reference.clone();
        if !self.periodic {
            self.span = if self.span > 0.0 {
                self.span
            } else {
                horizon.max(0.0)
            };
        }
        let h = self.settings.profile_step;
        let n = (self.span / h).ceil() as usize + 1;
        let samples: Vec<_> = (0..n)
            .map(|k| self.envelope_at(&reference, jets, concavity_margin, k as f64 * h))
            .collect();
        self.missing_jets = samples.iter().filter(|e| e.is_none()).count();
        self.envelope = samples
            .into_iter()
            .map(|e| e.unwrap_or((0.0, 0.0)))
            .collect();
        n
    }

    /// (σ_lo, σ*) at path time `s`: the smallest and the largest rate in
    /// [0, 1] (checked on 33 values of σ², exactly evaluated) whose motion
    /// along the path keeps the contact, the friction cone and the force
    /// budget. On a banked path (the paper's circle on its bowl) slow is
    /// not feasible: gravity down the wall needs the speed's centripetal
    /// force. Where no rate is, both are the rate of least demand. `None`
    /// where the terrain gives no jet.
    fn envelope_at<J: JetSource + ?Sized>(
        &self,
        reference: &TrajectoryReference,
        jets: &mut J,
        margin: f64,
        s: f64,
    ) -> Option<(f64, f64)> {
        let p = reference.at(s);
        let jet = jets.jet_at(p.theta.x, p.theta.y).ok()?;
        let Ok(geom) = ContactGeometry::new(p.theta.x, p.theta.y, &jet, self.body.radius, margin)
        else {
            return Some((0.0, 0.0));
        };
        let set = &self.settings;
        let q = UnitQuaternion::identity();
        // (feasible, demand |τ_xy|) at σ² = u.
        let check = |u: f64| -> (bool, f64) {
            let sigma = u.sqrt();
            let target = TrajectoryTarget {
                theta: p.theta,
                theta_dot: p.theta_dot * sigma,
                theta_ddot: p.theta_ddot * u,
            };
            let omega = geom.omega_from_theta_dot() * target.theta_dot;
            let terms = self.body.terms(&geom, &q, &omega);
            let out = self.law.evaluate_target(
                &self.body,
                &LawInput {
                    t: s,
                    geom: &geom,
                    q: &q,
                    omega: &omega,
                    psi: p.theta.z,
                    integral: &Vector3::zeros(),
                },
                &terms,
                &Target::Trajectory(target),
            );
            let lambda = out.contact_force_without_rotors;
            let normal = lambda.dot(&geom.n);
            let tangential = (lambda - normal * geom.n).norm();
            let tau = out.generalized_force;
            let demand = Vector2::new(tau.x, tau.y).norm();
            (
                normal >= set.normal_force_margin
                    && tangential <= (set.friction - set.friction_margin).max(0.0) * normal
                    && demand <= set.force_budget,
                demand,
            )
        };
        let steps = 32;
        let mut lo = None;
        let mut hi = None;
        let mut least = (f64::INFINITY, 0.0);
        for k in 0..=steps {
            let u = k as f64 / steps as f64;
            let (ok, demand) = check(u);
            if ok {
                lo.get_or_insert(u);
                hi = Some(u);
            }
            // Ties go to the faster rate: where the demand does not depend
            // on σ (a path at rest, a waypoint's end) the path must go on.
            if demand <= least.0 * (1.0 + 1e-9) + 1e-12 {
                least = (demand.min(least.0), u);
            }
        }
        Some(match (lo, hi) {
            (Some(lo), Some(hi)) => (lo.sqrt(), hi.sqrt()),
            _ => (least.1.sqrt(), least.1.sqrt()),
        })
    }

    /// σ* at path time `s` (1 where the envelope was not sampled).
    pub fn envelope(&self, s: f64) -> f64 {
        self.envelope_band(s).1
    }

    /// (σ_lo, σ*) at path time `s` ((0, 1) where the envelope was not
    /// sampled): the tighter of the two neighbouring samples.
    pub fn envelope_band(&self, s: f64) -> (f64, f64) {
        if self.envelope.is_empty() {
            return (0.0, 1.0);
        }
        let h = self.settings.profile_step;
        let n = self.envelope.len();
        let x = if self.periodic {
            (s / h).rem_euclid((n - 1) as f64)
        } else {
            (s / h).clamp(0.0, (n - 1) as f64)
        };
        let i = (x.floor() as usize).min(n - 2);
        let f = x - i as f64;
        // The tighter neighbour: the envelope is a limit, not an average.
        let (a, b) = (self.envelope[i], self.envelope[i + 1]);
        if f < 1e-12 {
            a
        } else {
            (a.0.max(b.0), a.1.min(b.1))
        }
    }
}
