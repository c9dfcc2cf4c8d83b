//! The one table of the set's pub-sub topics and the message type each
//! carries. Observers (the recorder, the live view, the gateway, the ROS 2
//! bridge), the deployment's checks and the schemas all read it here.
//!
//! iceoryx2 needs a subscriber's type at compile time, so the table is a
//! macro, [`with_topic_type!`](crate::with_topic_type), that calls a macro
//! of its user with the topic's type; [`type_name`] and [`schema`] are the
//! table read for a name.

use crate::schema::{Message, idl, schema_name};
use crate::topics;

/// Calls `$m!(Type)` with the message type of pub-sub topic `$topic` (a
/// `&str`), or evaluates `$otherwise` for a topic that is not one (the
/// request–response terrain service, the events, a typo).
///
/// ```
/// use rollo_interfaces::{schema::Message, topics, with_topic_type};
/// macro_rules! name { ($t:ty) => { Some(<$t as Message>::TYPE_NAME) } }
/// assert_eq!(with_topic_type!(topics::IMU, name, None), Some("rollo.ImuSample.v1"));
/// assert_eq!(with_topic_type!("sensors/imu2", name, None), None);
/// ```
#[macro_export]
macro_rules! with_topic_type {
    ($topic:expr, $m:ident, $otherwise:expr) => {{
        use $crate::topics as t;
        match $topic {
            x if x == t::IMU => $m!($crate::ImuSample),
            x if x == t::POSITION => $m!($crate::PositionFix),
            x if x == t::TRUTH => $m!($crate::TrueState),
            x if x == t::ESTIMATE => $m!($crate::StateEstimate),
            x if x == t::REFERENCE => $m!($crate::ControlReference),
            x if x == t::WRENCH => $m!($crate::WrenchRequest),
            x if x == t::ROTORS => $m!($crate::RotorCommand),
            x if x == t::DIAGNOSTICS => $m!($crate::Diagnostics),
            x if x == t::TERRAIN_ANSWERS => $m!($crate::TerrainAnswer),
            x if x == t::PATH_COMMAND => $m!($crate::PathCommand),
            x if x == t::MAP_UPDATE => $m!($crate::MapUpdate),
            x if x == $crate::waypoints::TOPIC => $m!($crate::WaypointCommand),
            x if x == $crate::px4::topics::REQUEST => $m!($crate::Px4Request),
            x if x == $crate::px4::topics::STATUS => $m!($crate::Px4Status),
            _ => $otherwise,
        }
    }};
}

/// Every pub-sub topic of the table, in its order: the chain's traffic
/// ([`OBSERVED`]) first.
pub const PUBSUB: [&str; 14] = [
    topics::IMU,
    topics::POSITION,
    topics::TRUTH,
    topics::ESTIMATE,
    topics::REFERENCE,
    topics::WRENCH,
    topics::ROTORS,
    topics::DIAGNOSTICS,
    topics::TERRAIN_ANSWERS,
    topics::PATH_COMMAND,
    topics::MAP_UPDATE,
    crate::waypoints::TOPIC,
    crate::px4::topics::REQUEST,
    crate::px4::topics::STATUS,
];

/// The chain's traffic as an observer takes it: what a recording holds,
/// what the live view shows, in this order (the first nine of [`PUBSUB`]).
pub const OBSERVED: [&str; 9] = first(PUBSUB);

/// The first `N` of `all`.
const fn first<const N: usize>(all: [&'static str; PUBSUB.len()]) -> [&'static str; N] {
    let mut out = [""; N];
    let mut i = 0;
    while i < N {
        out[i] = all[i];
        i += 1;
    }
    out
}

/// The versioned type name topic `topic` carries (`None`: not a pub-sub topic).
pub fn type_name(topic: &str) -> Option<&'static str> {
    macro_rules! name {
        ($t:ty) => {
            Some(<$t as Message>::TYPE_NAME)
        };
    }
    with_topic_type!(topic, name, None)
}

/// The struct name of topic `topic`'s type, e.g. `StateEstimate` (`None`:
/// not a pub-sub topic).
pub fn struct_name(topic: &str) -> Option<&'static str> {
    macro_rules! name {
        ($t:ty) => {
            Some(<$t as Message>::NAME)
        };
    }
    with_topic_type!(topic, name, None)
}

/// The schema of topic `topic`'s type: its name (`rollo::Type`) and its OMG
/// IDL (`None`: not a pub-sub topic).
pub fn schema(topic: &str) -> Option<(String, String)> {
    macro_rules! of {
        ($t:ty) => {
            Some((schema_name::<$t>(), idl::<$t>()))
        };
    }
    with_topic_type!(topic, of, None)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_pubsub_topic_has_one_type_and_no_two_share_one() {
        let mut names: Vec<_> = PUBSUB.iter().map(|t| type_name(t).unwrap()).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), PUBSUB.len());
        for t in OBSERVED {
            assert!(PUBSUB.contains(&t), "{t}");
        }
    }

    #[test]
    fn request_response_and_event_services_are_not_in_the_table() {
        for t in [
            topics::TERRAIN_JET,
            topics::TERRAIN_REQUEST_EVENT,
            topics::TERRAIN_ANSWER_EVENT,
            "sensors/imu/",
        ] {
            assert_eq!(type_name(t), None, "{t}");
            assert!(schema(t).is_none(), "{t}");
        }
    }

    #[test]
    fn a_schema_is_the_idl_of_the_type_carried() {
        let (name, text) = schema(topics::ESTIMATE).unwrap();
        assert_eq!(name, "rollo::StateEstimate");
        assert!(text.contains("struct StateEstimate"), "{text}");
    }
}
