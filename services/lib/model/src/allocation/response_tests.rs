use super::*;

const LAG: RotorResponse = RotorResponse {
    time_constant_s: 0.03,
    rate_limit_n_per_s: f64::INFINITY,
};
const LAG_AND_RATE: RotorResponse = RotorResponse {
    time_constant_s: 0.03,
    rate_limit_n_per_s: 40.0,
};
const RATE_ONLY: RotorResponse = RotorResponse {
    time_constant_s: 0.0,
    rate_limit_n_per_s: 40.0,
};

/// ḟ = clamp((u − f)/T, −r, r) by RK4 in steps of 1 µs: the ODE itself,
/// apart from the closed form.
fn integrated(r: &RotorResponse, f0: f64, u: f64, dt: f64) -> f64 {
    let rate = |f: f64| {
        let v = if r.time_constant_s == 0.0 {
            (u - f).signum() * f64::INFINITY
        } else {
            (u - f) / r.time_constant_s
        };
        v.clamp(-r.rate_limit_n_per_s, r.rate_limit_n_per_s)
    };
    let n = (dt / 1e-6).round() as usize;
    let h = dt / n as f64;
    let mut f = f0;
    for _ in 0..n {
        if r.time_constant_s == 0.0 {
            // A pure slew: at most r h per step, never past u.
            f += (u - f).clamp(-r.rate_limit_n_per_s * h, r.rate_limit_n_per_s * h);
            continue;
        }
        let k1 = rate(f);
        let k2 = rate(f + 0.5 * h * k1);
        let k3 = rate(f + 0.5 * h * k2);
        let k4 = rate(f + h * k3);
        f += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
    }
    f
}

#[test]
fn the_closed_form_is_the_ode_s_solution() {
    for r in [LAG, LAG_AND_RATE, RATE_ONLY] {
        for (f0, u) in [(0.0, 6.0), (6.0, 0.5), (2.0, 2.4), (3.0, 3.0), (1.0, 0.9)] {
            for dt in [1e-4, 1e-3, 0.01, 0.05, 0.2] {
                let exact = r.thrust_after(f0, u, dt);
                let ode = integrated(&r, f0, u, dt);
                // The clamp's corner costs RK4 a little where it is crossed.
                assert!(
                    (exact - ode).abs() < 1e-6,
                    "{r:?} {f0} → {u} after {dt}: {exact} vs {ode}"
                );
            }
        }
    }
}

#[test]
fn a_step_answers_with_one_minus_e_to_the_minus_t_over_t() {
    for k in 1..=5 {
        let t = k as f64 * 0.03;
        let want = 1.0 - (-(k as f64)).exp();
        assert!((LAG.thrust_after(0.0, 1.0, t) - want).abs() < 1e-15);
    }
    // The rate limit alone: 40 N/s reaches 2 N in 50 ms and stays.
    assert!((RATE_ONLY.thrust_after(0.0, 2.0, 0.025) - 1.0).abs() < 1e-15);
    assert_eq!(RATE_ONLY.thrust_after(0.0, 2.0, 0.06), 2.0);
}

#[test]
fn holding_a_command_in_two_pieces_is_holding_it_once() {
    for r in [LAG, LAG_AND_RATE, RATE_ONLY] {
        for (f0, u) in [(0.0, 6.0), (5.0, 1.0), (2.0, 2.3)] {
            let once = r.thrust_after(f0, u, 0.037);
            let twice = r.thrust_after(r.thrust_after(f0, u, 0.011), u, 0.026);
            assert!((once - twice).abs() < 1e-12, "{r:?}: {once} vs {twice}");
        }
    }
}

#[test]
fn the_mean_is_the_integral_of_the_thrust_over_the_hold() {
    for r in [LAG, LAG_AND_RATE, RATE_ONLY] {
        for (f0, u) in [(0.0, 6.0), (6.0, 0.5), (2.0, 2.4)] {
            for dt in [1e-3, 0.02, 0.1] {
                let n = 20_000;
                let h = dt / n as f64;
                // Midpoint rule on the closed form.
                let sum: f64 = (0..n)
                    .map(|k| r.thrust_after(f0, u, (k as f64 + 0.5) * h))
                    .sum();
                let mean = r.mean_thrust(f0, u, dt);
                assert!(
                    (mean - sum / n as f64).abs() < 1e-7,
                    "{r:?} {f0} → {u} over {dt}: {mean} vs {}",
                    sum / n as f64
                );
            }
        }
    }
}

#[test]
fn the_ideal_rotor_is_its_command_to_the_bit() {
    let mut rotors = RotorThrusts::new(RotorResponse::IDEAL);
    let u = Vector6::new(0.1, 1.0 / 3.0, 2.0, 5.999, 0.0, 3.3);
    rotors.set(0.123, u);
    assert_eq!(rotors.at(0.123), u);
    assert_eq!(rotors.at(0.5), u);
    assert_eq!(rotors.mean_over(0.2, 1e-3), u);
}

#[test]
fn the_thrust_is_continuous_when_the_command_changes() {
    let mut rotors = RotorThrusts::new(LAG_AND_RATE);
    rotors.set(0.0, Vector6::repeat(4.0));
    let before = rotors.at(0.02);
    // 40 N/s from rest: 0.8 N after 20 ms, on the way to 4 N.
    assert!((before[0] - 0.8).abs() < 1e-12, "{before}");
    rotors.set(0.02, Vector6::repeat(0.2));
    assert_eq!(rotors.at(0.02), before);
    assert!(rotors.at(0.021)[0] < before[0], "now falling towards 0.2 N");
    assert!(rotors.at(0.021)[0] > 0.2);
    assert_eq!(rotors.command(), Vector6::repeat(0.2));
}

#[test]
fn bad_responses_are_refused() {
    for (t, r) in [
        (-0.01, f64::INFINITY),
        (f64::NAN, f64::INFINITY),
        (f64::INFINITY, 1.0),
        (0.03, 0.0),
        (0.03, -1.0),
        (0.03, f64::NAN),
    ] {
        let resp = RotorResponse {
            time_constant_s: t,
            rate_limit_n_per_s: r,
        };
        assert!(resp.check().is_err(), "{resp:?}");
    }
    assert!(LAG_AND_RATE.check().is_ok() && RotorResponse::IDEAL.check().is_ok());
}
