//! The names of the set's processes, declared once: the chain, the drivers
//! that stand in for the plant, and the observers. Everything that names a
//! process — the deployment's `[processes.NAME]` plans, `--without`,
//! `rollo service NAME`, the results files, the launcher's stop order —
//! goes through [`Process`], so a misspelt name is refused where it is
//! written instead of silently matching nothing.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// A process of the set, a driver or an observer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Process {
    /// The terrain-map server (`terrain-map`).
    TerrainMap,
    /// The simulated robot (`plant`).
    Plant,
    /// The state estimator (`estimator`).
    Estimator,
    /// The fixed-rate controller (`controller`).
    Controller,
    /// The rotor allocator (`allocator`).
    Allocator,
    /// The PX4 flight-controller driver, in the plant's place (`px4`).
    Px4,
    /// The MCAP recorder (`recorder`).
    Recorder,
    /// The Foxglove live view (`foxglove`).
    Foxglove,
    /// The Zenoh gateway (`gateway`).
    Gateway,
    /// The ROS 2 bridge (`ros2`).
    Ros2,
}

/// What a process is to the set, which decides when the launcher stops it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Role {
    /// A driver of real hardware: stopped first, so that its outputs are
    /// safe while the chain still runs.
    Driver,
    /// A process of the chain: stopped after the drivers.
    Chain,
    /// An observer: stopped last, so that it sees the set's last messages.
    Observer,
}

impl Process {
    /// The chain, in start order.
    pub const CHAIN: [Process; 5] = [
        Process::TerrainMap,
        Process::Plant,
        Process::Estimator,
        Process::Controller,
        Process::Allocator,
    ];
    /// The drivers that stand in for the plant on a robot (started when the
    /// deployment has their section, with `--without plant`).
    pub const DRIVERS: [Process; 1] = [Process::Px4];
    /// The processes that only watch or relay the set (started on request,
    /// stopped after it).
    pub const OBSERVERS: [Process; 4] = [
        Process::Recorder,
        Process::Foxglove,
        Process::Gateway,
        Process::Ros2,
    ];
    /// Every process, the chain first.
    pub const ALL: [Process; 10] = [
        Process::TerrainMap,
        Process::Plant,
        Process::Estimator,
        Process::Controller,
        Process::Allocator,
        Process::Px4,
        Process::Recorder,
        Process::Foxglove,
        Process::Gateway,
        Process::Ros2,
    ];

    /// Its name: in deployment keys, on the command line, in `NAME.json`.
    pub const fn name(self) -> &'static str {
        match self {
            Process::TerrainMap => "terrain-map",
            Process::Plant => "plant",
            Process::Estimator => "estimator",
            Process::Controller => "controller",
            Process::Allocator => "allocator",
            Process::Px4 => "px4",
            Process::Recorder => "recorder",
            Process::Foxglove => "foxglove",
            Process::Gateway => "gateway",
            Process::Ros2 => "ros2",
        }
    }

    /// What it is to the set.
    pub const fn role(self) -> Role {
        match self {
            Process::Px4 => Role::Driver,
            Process::Recorder | Process::Foxglove | Process::Gateway | Process::Ros2 => {
                Role::Observer
            }
            _ => Role::Chain,
        }
    }

    /// The names of `list`, comma-separated (for messages).
    pub fn names(list: &[Process]) -> String {
        list.iter().map(|p| p.name()).collect::<Vec<_>>().join(", ")
    }
}

impl fmt::Display for Process {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A name that is no process of the set.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("no such process `{0}` (known: {known})", known = Process::names(&Process::ALL))]
pub struct UnknownProcess(pub String);

impl FromStr for Process {
    type Err = UnknownProcess;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Process::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| UnknownProcess(s.to_string()))
    }
}

impl Serialize for Process {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

impl<'de> Deserialize<'de> for Process {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_name_reads_back_as_its_process() {
        for p in Process::ALL {
            assert_eq!(p.name().parse::<Process>(), Ok(p));
            assert_eq!(p.to_string(), p.name());
        }
        let e = "contoller".parse::<Process>().unwrap_err();
        assert_eq!(e, UnknownProcess("contoller".into()));
        assert!(e.to_string().contains("`contoller`") && e.to_string().contains("controller"));
    }

    #[test]
    fn the_lists_are_the_roles_and_together_every_process_once() {
        let mut listed: Vec<Process> = Process::CHAIN
            .into_iter()
            .chain(Process::DRIVERS)
            .chain(Process::OBSERVERS)
            .collect();
        listed.sort();
        assert_eq!(listed, Process::ALL.to_vec());
        assert!(Process::CHAIN.iter().all(|p| p.role() == Role::Chain));
        assert!(Process::DRIVERS.iter().all(|p| p.role() == Role::Driver));
        assert!(
            Process::OBSERVERS
                .iter()
                .all(|p| p.role() == Role::Observer)
        );
    }

    #[test]
    fn the_stop_order_is_drivers_then_the_chain_then_observers() {
        // The launcher stops by role in this order (`Role`'s `Ord`).
        assert!(Role::Driver < Role::Chain && Role::Chain < Role::Observer);
        let mut all = Process::ALL.to_vec();
        all.sort_by_key(|p| p.role());
        assert_eq!(all[0], Process::Px4);
        assert_eq!(&all[6..], &Process::OBSERVERS);
    }

    #[test]
    fn a_deployment_key_is_a_process_or_an_error_naming_it() {
        let m: std::collections::BTreeMap<Process, u32> =
            toml::from_str("plant = 1\nterrain-map = 2").unwrap();
        assert_eq!(m[&Process::TerrainMap], 2);
        let e = toml::from_str::<std::collections::BTreeMap<Process, u32>>("plnat = 1")
            .unwrap_err()
            .to_string();
        assert!(e.contains("no such process `plnat`"), "{e}");
    }
}
