//! Unit tests of the typed counters: the flat map of the results file, both ways.

use super::*;
use crate::results::ServiceResult;

/// Every struct goes into the flat map and back unchanged, with its
/// fields under their names, `None` left out and the flattened keys kept.
fn round_trip<C: Counts + PartialEq + std::fmt::Debug>(c: C, keys: &[&str]) {
    let mut r = ServiceResult::default();
    r.set_counts(&c);
    for k in keys {
        assert!(
            r.counters.contains_key(*k),
            "{} lacks `{k}`: {:?}",
            C::PROCESS,
            r.counters
        );
    }
    assert_eq!(r.counts::<C>(), c);
}

#[test]
fn every_process_counts_go_into_the_file_and_back() {
    let mut inputs = InputRefusals::new();
    inputs.insert("input.rotors.non_finite".into(), 3);
    round_trip(
        PlantCounts {
            steps: 7,
            inputs: inputs.clone(),
            ..Default::default()
        },
        &["steps", "input.rotors.non_finite", "faults_injected"],
    );
    round_trip(
        EstimatorCounts {
            estimates: 2,
            fixes_fused: Some(1),
            inputs: inputs.clone(),
            ..Default::default()
        },
        &["estimates", "fixes_fused"],
    );
    round_trip(
        ControllerCounts {
            cycles: 9,
            governor_transition_end_us: Some(1_500_000),
            inputs: inputs.clone(),
            ..Default::default()
        },
        &["cycles", "deadline_misses", "governor_transition_end_us"],
    );
    round_trip(
        AllocatorCounts {
            commands: 4,
            inputs,
            ..Default::default()
        },
        &["commands"],
    );
    round_trip(
        TerrainMapCounts {
            answers: 1,
            tiles_bad: Some(0),
            ..Default::default()
        },
        &["answers", "tiles_bad"],
    );
    round_trip(
        RecorderCounts {
            messages: 5,
            ..Default::default()
        },
        &["messages", "missed"],
    );
    round_trip(
        FoxgloveCounts {
            forwarded: 5,
            ..Default::default()
        },
        &["forwarded"],
    );
    let mut per_topic = BTreeMap::new();
    per_topic.insert("out.state/estimate.forwarded".into(), 8);
    round_trip(
        GatewayCounts {
            maps_admitted: 1,
            per_topic: per_topic.clone(),
            ..Default::default()
        },
        &[
            "in.terrain/map.admitted",
            "terrain.late",
            "out.state/estimate.forwarded",
        ],
    );
    round_trip(
        Ros2Counts {
            looks: 1,
            per_topic,
            ..Default::default()
        },
        &["looks"],
    );
    round_trip(
        Px4Counts {
            heartbeats: 10,
            ..Default::default()
        },
        &["heartbeats"],
    );
}

#[test]
fn absent_options_stay_out_of_the_file() {
    let mut r = ServiceResult::default();
    r.set_counts(&EstimatorCounts::default());
    assert!(!r.counters.contains_key("fixes_fused"));
    assert!(!r.counters.contains_key("terrain_taylor_hits"));
    assert_eq!(r.counts::<EstimatorCounts>().fixes_fused, None);
}

#[test]
fn another_process_counters_are_not_read_as_named_fields() {
    // A controller's file read as a plant's: no plant field is
    // invented, everything unknown lands in the flattened map.
    let mut r = ServiceResult::default();
    r.set_counts(&ControllerCounts {
        cycles: 3,
        ..Default::default()
    });
    let p = r.counts::<PlantCounts>();
    assert_eq!(p.steps, 0);
    assert_eq!(p.inputs.get("cycles"), Some(&3));
}
