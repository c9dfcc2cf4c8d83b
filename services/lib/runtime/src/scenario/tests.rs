//! Unit tests of the scenario parameters: presets round-trip, overrides and their errors, checks by key.

use super::*;

/// The key a refused override names, as a value.
fn refused_key(pairs: &[&str]) -> String {
    let paper = Scenario::paper_trajectory();
    let pairs: Vec<String> = pairs.iter().map(|p| p.to_string()).collect();
    ScenarioConfig::from_scenario(&paper)
        .with_overrides(None, &pairs)
        .unwrap()
        .build("x")
        .unwrap_err()
        .key
}

#[test]
fn a_refused_scenario_names_its_key_as_a_value() {
    assert_eq!(refused_key(&["mass=-1.0"]), "mass");
    assert_eq!(refused_key(&["concavity_margin=1.5"]), "concavity_margin");
    assert_eq!(refused_key(&["kp=[1.0, -2.0, 0.0]"]), "kp");
    assert_eq!(
        refused_key(&["reference.kind=\"constant-angular-velocity\""]),
        "reference"
    );
    assert_eq!(refused_key(&["plant.mass=0.0"]), "plant.mass");
    assert_eq!(
        refused_key(&["rotor_time_constant_s=-0.01"]),
        "rotor_time_constant_s"
    );
    assert_eq!(
        refused_key(&["rotor_rate_limit_n_per_s=0"]),
        "rotor_rate_limit_n_per_s"
    );
    assert_eq!(
        refused_key(&["plant.rotor_time_constant_s=nan"]),
        "plant.rotor_time_constant_s"
    );
    assert_eq!(
        refused_key(&["plant.rotor_gains=[1, 1, 1, 0, 1, 1]"]),
        "plant.rotor_gains"
    );
}

#[test]
fn rotor_responses_round_trip_and_the_plant_s_default_to_the_nominal() {
    let pairs = |p: &[&str]| -> Vec<String> { p.iter().map(|s| s.to_string()).collect() };
    let base = ScenarioConfig::from_scenario(&Scenario::robot_trajectory());
    let nominal = base
        .with_overrides(None, &pairs(&["rotor_time_constant_s=0.03"]))
        .unwrap()
        .build("x")
        .unwrap();
    assert_eq!(nominal.rotor_response.time_constant_s, 0.03);
    assert_eq!(
        nominal.plant_rotors, None,
        "the plant's are the nominal ones"
    );
    assert_eq!(nominal.true_rotors().response, nominal.rotor_response);
    let own = base
        .with_overrides(
            None,
            &pairs(&[
                "rotor_time_constant_s=0.03",
                "plant.rotor_time_constant_s=0.05",
                "plant.rotor_rate_limit_n_per_s=40",
                "plant.rotor_gains=[0.9, 1, 1, 1, 1, 1.1]",
            ]),
        )
        .unwrap()
        .build("x")
        .unwrap();
    let truth = own.true_rotors();
    assert_eq!(truth.response.time_constant_s, 0.05);
    assert_eq!(truth.response.rate_limit_n_per_s, 40.0);
    assert_eq!(truth.gains, [0.9, 1.0, 1.0, 1.0, 1.0, 1.1]);
    assert_eq!(own.rotor_response.rate_limit_n_per_s, f64::INFINITY);
    for s in [nominal, own] {
        let back = ScenarioConfig::from_scenario(&s).build("x").unwrap();
        assert_eq!(back, s);
    }
}

#[test]
fn presets_round_trip_through_the_config() {
    for name in Scenario::NAMES {
        let s = Scenario::by_name(name).unwrap();
        let back = ScenarioConfig::from_scenario(&s).build(name).unwrap();
        assert_eq!(back, s, "{name}");
    }
}

#[test]
fn printed_parameters_list_every_key_and_read_back() {
    for name in Scenario::NAMES {
        let c = ScenarioConfig::from_scenario(&Scenario::by_name(name).unwrap());
        let text = c.to_toml().unwrap();
        let back: ScenarioConfig = toml::from_str(&text).unwrap();
        assert_eq!(back, c, "{name}");
        // The derived keys, uncommented, give the same scenario.
        let explicit: String = text
            .lines()
            .map(|l| {
                l.strip_prefix("# ")
                    .map_or(l, |r| r.split("  (").next().unwrap())
            })
            .collect::<Vec<_>>()
            .join("\n");
        let e: ScenarioConfig = toml::from_str(&explicit).unwrap();
        for key in ["inertia", "drag_area"] {
            assert!(explicit.contains(&format!("\n{key} = ")), "{name}: {key}");
        }
        let (a, b) = (c.build(name).unwrap(), e.build(name).unwrap());
        assert!(
            (a.body.inertia_body - b.body.inertia_body).norm() < 1e-12,
            "{name}"
        );
        assert_eq!(a.body.drag, b.body.drag, "{name}");
    }
}

#[test]
fn a_refused_override_carries_its_file_line_and_pair_as_fields() {
    let base = ScenarioConfig::from_scenario(&Scenario::paper_trajectory());
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("params.toml");
    std::fs::write(&file, "mass = 2.0\n\nradiuss = 0.3\n").unwrap();
    match base.with_overrides(Some(&file), &[]).unwrap_err() {
        ParamError::File {
            path,
            line,
            message,
        } => {
            assert_eq!(path, file);
            assert_eq!(line, Some(3), "{message}");
            assert!(message.contains("radiuss"), "{message}");
        }
        e => panic!("not a file error: {e}"),
    }
    std::fs::write(&file, "mass = = 2\n").unwrap();
    assert!(matches!(
        base.with_overrides(Some(&file), &[]).unwrap_err(),
        ParamError::File { line: Some(1), .. }
    ));
    match base.with_overrides(None, &["mass".into()]).unwrap_err() {
        ParamError::Pair { pair, message } => {
            assert_eq!(pair, "mass");
            assert_eq!(message, "expected key=value");
        }
        e => panic!("not a pair error: {e}"),
    }
    let missing = dir.path().join("none.toml");
    assert!(matches!(
        base.with_overrides(Some(&missing), &[]).unwrap_err(),
        ParamError::Read { path, .. } if path == missing
    ));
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
    let built = c.build("x").unwrap();
    assert!(matches!(
        built.law,
        Law::Trajectory { reference: TrajectoryReference::Circle { radius, .. }, .. } if radius == 4.0
    ));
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
