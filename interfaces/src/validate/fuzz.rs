//! The body of the `messages` fuzz target: every check on arbitrary bytes.

use crate::{
    ImuSample, MapUpdate, PathCommand, PositionFix, RotorCommand, StateEstimate, TerrainAnswer,
    TerrainQuery, WrenchRequest, terrain_status, wrench_flags,
};

use super::{
    Inbox, estimate, fix, imu, limits, map_update, path_command, rotor, terrain_answer,
    terrain_query, wrench,
};

/// Runs the checks on arbitrary bytes and panics where one admits what it
/// must not: the body of the `messages` fuzz target (`fuzz/`) and of its
/// regression test. Byte 0 picks the message type, bytes 1–8 the clock,
/// the rest are the message's bytes (any bytes are a message: plain data);
/// then the remaining bytes as (publisher, sequence) pairs for an [`Inbox`].
#[doc(hidden)]
pub fn exercise(data: &[u8]) {
    fn load<T: crate::schema::Message>(b: &[u8]) -> Option<T> {
        let n = std::mem::size_of::<T>();
        let mut cdr = crate::schema::CDR_LE.to_vec();
        cdr.extend_from_slice(b.get(..n)?);
        crate::schema::from_cdr(&cdr)
    }
    let Some((&which, rest)) = data.split_first() else {
        return;
    };
    let Some(now) = rest.get(..8) else {
        return;
    };
    let now = u64::from_le_bytes(now.try_into().expect("8 bytes"));
    let body = &rest[8..];
    let fin = |v: &[f64]| v.iter().all(|x| x.is_finite());
    match which % 9 {
        0 => {
            if let Some(m) = load::<ImuSample>(body)
                && imu(&m, now).is_ok()
            {
                assert!(fin(&m.gyro) && fin(&m.accel));
                assert!(m.gyro.iter().all(|g| g.abs() <= limits::GYRO_RADPS));
            }
        }
        1 => {
            if let Some(m) = load::<PositionFix>(body)
                && fix(&m, now).is_ok()
            {
                assert!(fin(&m.position));
            }
        }
        2 => {
            if let Some(m) = load::<StateEstimate>(body)
                && estimate(&m, now).is_ok()
            {
                assert!(fin(&m.contact) && fin(&m.omega) && fin(&m.orientation));
                assert!(m.header.publish_ns <= now.saturating_add(limits::FUTURE_NS));
            }
        }
        3 => {
            if let Some(m) = load::<WrenchRequest>(body)
                && wrench(&m, now).is_ok()
            {
                assert!(fin(&m.generalized_force));
                if m.flags & wrench_flags::HOLD == 0 {
                    assert!(m.g_transpose.iter().all(|r| fin(r)));
                }
            }
        }
        4 => {
            if let Some(m) = load::<RotorCommand>(body)
                && rotor(&m, 0.0, 6.0, now).is_ok()
            {
                assert!(m.thrust.iter().all(|f| (0.0..=6.0).contains(f)));
            }
        }
        5 => {
            if let Some(m) = load::<TerrainQuery>(body) {
                let _ = terrain_query(&m);
            }
            if let Some(m) = load::<TerrainAnswer>(body)
                && terrain_answer(&m).is_ok()
                && m.status == terrain_status::OK
            {
                assert!(fin(&m.jet));
            }
        }
        7 => {
            if let Some(m) = load::<PathCommand>(body)
                && path_command(&m, now).is_ok()
            {
                assert!(fin(&m.parameters) && m.start_time_s.is_finite());
                assert!((1..=3).contains(&m.kind));
            }
        }
        8 => {
            if let Some(m) = load::<MapUpdate>(body)
                && map_update(&m, now).is_ok()
            {
                assert!(m.size_bytes > 0 && m.size_bytes <= limits::MAP_BYTES);
            }
        }
        _ => {
            let mut inbox = Inbox::default();
            let mut last: Vec<(u128, u64)> = Vec::new();
            for pair in body.chunks_exact(3) {
                let publisher = u128::from(pair[0] % 4);
                let seq = u64::from(u16::from_le_bytes([pair[1], pair[2]]));
                if inbox.admit(publisher, seq, Ok(())) {
                    if let Some(l) = last.iter_mut().find(|l| l.0 == publisher) {
                        assert!(seq > l.1, "{seq} admitted after {}", l.1);
                        l.1 = seq;
                    } else {
                        last.push((publisher, seq));
                    }
                }
            }
        }
    }
}
