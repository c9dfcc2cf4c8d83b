//! Failure injection in the set's own publishers (as PX4's `failure`
//! command): the deployment's `[[faults]]` entries make a publisher corrupt
//! `count` of its messages from `at_s` seconds after the set's start, one
//! per message, so every receiver's checks are exercised on the real
//! streams and their counts can be compared with what was injected. Off
//! unless the deployment lists faults.
//!
//! ```toml
//! [[faults]]
//! topic = "sensors/imu"   # which publisher: the plant's IMU
//! kind = "nan"            # nan, infinity, out-of-range, quaternion, future, past, repeat, gap
//! at_s = 2.0
//! count = 5
//! ```

use crate::ipc::IpcError;
use iceoryx2::prelude::ZeroCopySend;
use rollo_interfaces::{
    Header, ImuSample, PositionFix, RotorCommand, StateEstimate, WrenchRequest, topics,
    wrench_flags,
};
use serde::{Deserialize, Serialize};

use crate::clock::now_ns;
use crate::error::{Invalid, invalid};
use crate::ipc::Pub;

/// What a fault does to a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FaultKind {
    /// A NaN in the message's main value.
    Nan,
    /// An infinity in the message's main value.
    Infinity,
    /// A finite value beyond the contract's limits.
    OutOfRange,
    /// The orientation scaled off unit norm (messages that carry one).
    Quaternion,
    /// Both time stamps one second in the future.
    Future,
    /// Both time stamps ten seconds in the past.
    Past,
    /// The message sent twice with the same sequence number.
    Repeat,
    /// One sequence number skipped before the message (a lost sample).
    Gap,
}

impl FaultKind {
    /// Every kind.
    pub const ALL: [FaultKind; 8] = [
        FaultKind::Nan,
        FaultKind::Infinity,
        FaultKind::OutOfRange,
        FaultKind::Quaternion,
        FaultKind::Future,
        FaultKind::Past,
        FaultKind::Repeat,
        FaultKind::Gap,
    ];
}

/// One `[[faults]]` entry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultSpec {
    /// The topic whose publisher corrupts its messages (one of [`TOPICS`]).
    pub topic: String,
    /// What it does.
    pub kind: FaultKind,
    /// From when, after the set's start (s).
    pub at_s: f64,
    /// How many messages (count, at least 1).
    pub count: u64,
}

/// The topics whose publishers can inject faults.
pub const TOPICS: [&str; 5] = [
    topics::IMU,
    topics::POSITION,
    topics::ESTIMATE,
    topics::WRENCH,
    topics::ROTORS,
];

impl FaultSpec {
    /// Checks the entry; `i` is its index in `faults`.
    pub fn validate(&self, i: usize) -> Result<(), Invalid> {
        if !TOPICS.contains(&self.topic.as_str()) {
            return Err(invalid(
                format!("faults[{i}].topic"),
                format!(
                    "`{}` has no fault injection (one of {})",
                    self.topic,
                    TOPICS.join(", ")
                ),
            ));
        }
        let has_orientation = [topics::POSITION, topics::ESTIMATE, topics::WRENCH];
        if self.kind == FaultKind::Quaternion && !has_orientation.contains(&self.topic.as_str()) {
            return Err(invalid(
                format!("faults[{i}].kind"),
                format!(
                    "`quaternion` needs a message with an orientation ({})",
                    has_orientation.join(", ")
                ),
            ));
        }
        if !(self.at_s.is_finite() && self.at_s >= 0.0) {
            return Err(invalid(
                format!("faults[{i}].at_s"),
                format!("must be finite and non-negative, got {}", self.at_s),
            ));
        }
        if self.count == 0 {
            return Err(invalid(format!("faults[{i}].count"), "must be at least 1"));
        }
        Ok(())
    }
}

/// A message a fault can be injected into.
pub trait Corrupt: Copy + std::fmt::Debug + ZeroCopySend + 'static {
    /// The header.
    fn header_mut(&mut self) -> &mut Header;
    /// Applies a value fault (not the time or sequence ones).
    fn corrupt(&mut self, kind: FaultKind);
}

fn off_unit(q: &mut [f64; 4]) {
    for v in q.iter_mut() {
        *v *= 1.01;
    }
}

impl Corrupt for ImuSample {
    fn header_mut(&mut self) -> &mut Header {
        &mut self.header
    }
    fn corrupt(&mut self, kind: FaultKind) {
        match kind {
            FaultKind::Nan => self.gyro[0] = f64::NAN,
            FaultKind::Infinity => self.accel[2] = f64::INFINITY,
            FaultKind::OutOfRange => self.gyro[1] = 100.0,
            _ => {}
        }
    }
}

impl Corrupt for PositionFix {
    fn header_mut(&mut self) -> &mut Header {
        &mut self.header
    }
    fn corrupt(&mut self, kind: FaultKind) {
        match kind {
            FaultKind::Nan => self.position[0] = f64::NAN,
            FaultKind::Infinity => self.position[1] = f64::NEG_INFINITY,
            FaultKind::OutOfRange => self.position[2] = 1.0e6,
            FaultKind::Quaternion => {
                self.has_orientation = 1;
                off_unit(&mut self.orientation);
            }
            _ => {}
        }
    }
}

impl Corrupt for StateEstimate {
    fn header_mut(&mut self) -> &mut Header {
        &mut self.header
    }
    fn corrupt(&mut self, kind: FaultKind) {
        match kind {
            FaultKind::Nan => self.omega[0] = f64::NAN,
            FaultKind::Infinity => self.contact[1] = f64::INFINITY,
            FaultKind::OutOfRange => self.omega[2] = 1.0e3,
            FaultKind::Quaternion => off_unit(&mut self.orientation),
            _ => {}
        }
    }
}

impl Corrupt for WrenchRequest {
    fn header_mut(&mut self) -> &mut Header {
        &mut self.header
    }
    fn corrupt(&mut self, kind: FaultKind) {
        match kind {
            FaultKind::Nan => self.generalized_force[0] = f64::NAN,
            FaultKind::Infinity => self.generalized_force[2] = f64::INFINITY,
            FaultKind::OutOfRange => self.generalized_force[1] = 1.0e7,
            FaultKind::Quaternion => {
                // A hold carries no orientation to check: make it a command.
                self.flags &= !wrench_flags::HOLD;
                if self.orientation == [0.0; 4] {
                    self.orientation = [1.0, 0.0, 0.0, 0.0];
                }
                off_unit(&mut self.orientation);
            }
            _ => {}
        }
    }
}

impl Corrupt for RotorCommand {
    fn header_mut(&mut self) -> &mut Header {
        &mut self.header
    }
    fn corrupt(&mut self, kind: FaultKind) {
        match kind {
            FaultKind::Nan => self.thrust[0] = f64::NAN,
            FaultKind::Infinity => self.thrust[3] = f64::INFINITY,
            FaultKind::OutOfRange => self.thrust[2] = 1.0e5,
            _ => {}
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Active {
    kind: FaultKind,
    at_ns: u64,
    remaining: u64,
}

/// A publisher's fault injection: every message goes through
/// [`Injector::send`], which corrupts the ones the faults pick.
#[derive(Debug, Clone, Default)]
pub struct Injector {
    active: Vec<Active>,
    seq_offset: u64,
    /// Messages corrupted so far (count).
    pub injected: u64,
}

impl Injector {
    /// The faults of `faults` on `topic`, timed from the set's start `epoch_ns`.
    pub fn new(faults: &[FaultSpec], topic: &str, epoch_ns: u64) -> Self {
        Self {
            active: faults
                .iter()
                .filter(|f| f.topic == topic)
                .map(|f| Active {
                    kind: f.kind,
                    at_ns: epoch_ns + (f.at_s * 1e9) as u64,
                    remaining: f.count,
                })
                .collect(),
            seq_offset: 0,
            injected: 0,
        }
    }

    fn take(&mut self, now: u64) -> Option<FaultKind> {
        let a = self
            .active
            .iter_mut()
            .find(|a| a.remaining > 0 && now >= a.at_ns)?;
        a.remaining -= 1;
        self.injected += 1;
        Some(a.kind)
    }

    /// The number a message sent past the injector must carry: `seq` shifted
    /// by the gaps injected so far, so the receiver does not take it for a
    /// repeat.
    pub fn sequence(&self, seq: u64) -> u64 {
        seq + self.seq_offset
    }

    /// Publishes `msg` on `p`, corrupted if a fault is due. The publisher's
    /// sequence numbers shift by the gaps injected so far.
    pub fn send<T: Corrupt>(&mut self, p: &Pub<T>, mut msg: T) -> Result<(), IpcError> {
        if self.active.is_empty() {
            p.send_copy(msg).map_err(IpcError::send("publishing"))?;
            return Ok(());
        }
        msg.header_mut().seq += self.seq_offset;
        let now = now_ns();
        match self.take(now) {
            None => {}
            Some(FaultKind::Repeat) => {
                p.send_copy(msg).map_err(IpcError::send("publishing"))?;
            }
            Some(FaultKind::Gap) => {
                self.seq_offset += 1;
                msg.header_mut().seq += 1;
            }
            Some(FaultKind::Future) => {
                let h = msg.header_mut();
                h.origin_ns = now + 1_000_000_000;
                h.publish_ns = h.origin_ns;
            }
            Some(FaultKind::Past) => {
                let h = msg.header_mut();
                h.origin_ns = now.saturating_sub(10_000_000_000);
                h.publish_ns = h.origin_ns;
            }
            Some(kind) => msg.corrupt(kind),
        }
        p.send_copy(msg).map_err(IpcError::send("publishing"))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rollo_interfaces::validate::{self, Reject};

    /// Each value fault makes the contract's check refuse the message, with
    /// the reason the fault stands for.
    #[test]
    fn every_value_fault_is_refused_for_its_reason() {
        let now = 100_000_000_000;
        let h = Header::new(1, now, now);
        let est = StateEstimate {
            header: h,
            orientation: [1.0, 0.0, 0.0, 0.0],
            flags: rollo_interfaces::estimate_flags::ALL_VALID,
            ..StateEstimate::default()
        };
        let cases = [
            (FaultKind::Nan, Reject::NonFinite),
            (FaultKind::Infinity, Reject::NonFinite),
            (FaultKind::OutOfRange, Reject::OutOfRange),
            (FaultKind::Quaternion, Reject::NotUnitQuaternion),
        ];
        for (kind, want) in cases {
            let mut e = est;
            e.corrupt(kind);
            assert_eq!(validate::estimate(&e, now), Err(want), "{kind:?}");
            let mut w = WrenchRequest {
                header: h,
                flags: wrench_flags::HOLD,
                ..WrenchRequest::default()
            };
            w.corrupt(kind);
            assert!(validate::wrench(&w, now).is_err(), "{kind:?} on a hold");
            let mut f = PositionFix {
                header: h,
                orientation: [1.0, 0.0, 0.0, 0.0],
                ..PositionFix::default()
            };
            f.corrupt(kind);
            assert_eq!(validate::fix(&f, now), Err(want), "{kind:?}");
            if kind != FaultKind::Quaternion {
                let mut i = ImuSample {
                    header: h,
                    ..ImuSample::default()
                };
                i.corrupt(kind);
                assert_eq!(validate::imu(&i, now), Err(want), "{kind:?}");
                let mut r = RotorCommand {
                    header: h,
                    ..RotorCommand::default()
                };
                r.corrupt(kind);
                assert_eq!(validate::rotor(&r, 0.0, 6.0, now), Err(want), "{kind:?}");
            }
        }
    }

    #[test]
    fn entries_are_checked() {
        let ok = FaultSpec {
            topic: topics::IMU.into(),
            kind: FaultKind::Nan,
            at_s: 1.0,
            count: 3,
        };
        assert!(ok.validate(0).is_ok());
        let e = FaultSpec {
            kind: FaultKind::Quaternion,
            ..ok.clone()
        }
        .validate(2)
        .unwrap_err()
        .to_string();
        assert!(e.contains("faults[2].kind"), "{e}");
        let e = FaultSpec {
            topic: "diagnostics".into(),
            ..ok.clone()
        }
        .validate(0)
        .unwrap_err()
        .to_string();
        assert!(e.contains("faults[0].topic"), "{e}");
        let e = FaultSpec { count: 0, ..ok }
            .validate(1)
            .unwrap_err()
            .to_string();
        assert!(e.contains("faults[1].count"), "{e}");
    }
}
