//! The rotors' response in a scenario's parameters: the nominal one the
//! controller knows (`rotor_time_constant_s`, `rotor_rate_limit_n_per_s`)
//! and the plant's own (`[plant]`: the same keys, and `rotor_gains`).

use super::*;

/// A rotor response from its keys, checked: an error names the key.
fn response_of(
    (t_key, t): (&str, f64),
    (r_key, r): (&str, Option<f64>),
) -> Result<RotorResponse, Invalid> {
    let response = RotorResponse {
        time_constant_s: t,
        rate_limit_n_per_s: r.unwrap_or(f64::INFINITY),
    };
    if !(t.is_finite() && t >= 0.0) {
        return Err(invalid(
            t_key,
            format!("must be a finite number ≥ 0 s, got {t}"),
        ));
    }
    if let Some(r) = r
        && !(r.is_finite() && r > 0.0)
    {
        return Err(invalid(
            r_key,
            format!("must be a positive finite number of N/s, got {r}"),
        ));
    }
    Ok(response)
}

impl PlantTruth {
    /// With the plant's rotors of `s` where they differ from its nominal ones.
    pub(super) fn with_rotors(mut self, s: &Scenario) -> Self {
        if let Some(r) = s.plant_rotors {
            let nominal = s.rotor_response;
            self.rotor_time_constant_s = (r.response.time_constant_s != nominal.time_constant_s)
                .then_some(r.response.time_constant_s);
            self.rotor_rate_limit_n_per_s = (r.response.rate_limit_n_per_s
                != nominal.rate_limit_n_per_s
                && r.response.rate_limit_n_per_s.is_finite())
            .then_some(r.response.rate_limit_n_per_s);
            self.rotor_gains = (r.gains != [1.0; 6]).then_some(r.gains);
        }
        self
    }
}

impl ScenarioConfig {
    /// The rotors' nominal response (`rotor_time_constant_s`,
    /// `rotor_rate_limit_n_per_s`).
    pub(super) fn rotor_response(&self) -> Result<RotorResponse, Invalid> {
        response_of(
            ("rotor_time_constant_s", self.rotor_time_constant_s),
            ("rotor_rate_limit_n_per_s", self.rotor_rate_limit_n_per_s),
        )
    }

    /// The plant's rotors from `[plant]` on top of the nominal ones, or
    /// `None` if they are those.
    pub(super) fn plant_rotors(
        &self,
        nominal: &RotorResponse,
    ) -> Result<Option<PlantRotors>, Invalid> {
        let p = self.plant;
        let response = response_of(
            (
                "plant.rotor_time_constant_s",
                p.rotor_time_constant_s.unwrap_or(nominal.time_constant_s),
            ),
            (
                "plant.rotor_rate_limit_n_per_s",
                p.rotor_rate_limit_n_per_s.or(self.rotor_rate_limit_n_per_s),
            ),
        )?;
        let gains = p.rotor_gains.unwrap_or([1.0; 6]);
        if let Some(g) = gains.iter().find(|g| !(g.is_finite() && **g > 0.0)) {
            return Err(invalid(
                "plant.rotor_gains",
                format!("each must be a positive finite number, got {g}"),
            ));
        }
        let rotors = PlantRotors { response, gains };
        Ok((response != *nominal || gains != [1.0; 6]).then_some(rotors))
    }
}
