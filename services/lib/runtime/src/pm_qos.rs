//! The kernel's CPU latency QoS (PM QoS): while a process holds
//! `/dev/cpu_dma_latency` open with a value written to it, no core enters
//! an idle state whose exit latency is longer than that value (µs). At 0
//! the cores stay out of deep halts (on this kind of VM, haltpoll's halt),
//! so a wake-up does not pay to leave one: the cost is power and heat,
//! since an idle core no longer sleeps deeply. Closing the file (or dying)
//! drops the request. cyclictest holds it at 0 by default.
//!
//! [`CpuLatencyHold::request`] makes the request; [`PmQosReport`] says what
//! a run got, held or refused and why.

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::Path;

use serde::{Deserialize, Serialize};

/// The kernel's interface.
pub const DEVICE: &str = "/dev/cpu_dma_latency";

/// What a run asked of PM QoS and what it got.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct PmQosReport {
    /// The latency asked for (µs); `None`: not asked (the deployment's
    /// `cpu_dma_latency_us` is `"off"`).
    pub requested_us: Option<u32>,
    /// Whether the request is held for the run's life.
    pub held: bool,
    /// Why it was refused (no permission, no device, …), if it was.
    pub refused: Option<String>,
}

impl PmQosReport {
    /// One line: `held at 0 µs`, `refused (…)` or `not asked`.
    pub fn summary(&self) -> String {
        match (self.requested_us, self.held, &self.refused) {
            (None, ..) => "not asked (cpu_dma_latency_us = \"off\")".into(),
            (Some(us), true, _) => format!("held at {us} µs ({DEVICE})"),
            (Some(us), false, why) => format!(
                "{us} µs refused: {}",
                why.as_deref().unwrap_or("unknown reason")
            ),
        }
    }
}

/// A held CPU latency request; dropped, the request ends.
#[derive(Debug)]
pub struct CpuLatencyHold {
    _file: File,
    us: u32,
}

impl CpuLatencyHold {
    /// Asks the kernel (through [`DEVICE`]) to keep every core's wake-up
    /// latency at or below `us` µs for as long as the hold lives.
    pub fn request(us: u32) -> Result<Self, String> {
        Self::request_at(Path::new(DEVICE), us)
    }

    /// As [`Self::request`], through the device at `path` (a test's file).
    pub fn request_at(path: &Path, us: u32) -> Result<Self, String> {
        let value =
            i32::try_from(us).map_err(|_| format!("{us} µs is above the kernel's range"))?;
        let mut file = OpenOptions::new()
            .write(true)
            .open(path)
            .map_err(|e| match e.kind() {
                std::io::ErrorKind::NotFound => {
                    format!(
                        "no device: {} does not exist (kernel without PM QoS)",
                        path.display()
                    )
                }
                std::io::ErrorKind::PermissionDenied => format!(
                    "no permission to open {} (root, or a udev rule giving this user write access)",
                    path.display()
                ),
                _ => format!("opening {}: {e}", path.display()),
            })?;
        // The kernel takes the value as a binary s32 (or as hex text).
        file.write_all(&value.to_ne_bytes())
            .map_err(|e| format!("writing {} to {}: {e}", us, path.display()))?;
        Ok(Self { _file: file, us })
    }

    /// The latency held (µs).
    pub fn us(&self) -> u32 {
        self.us
    }
}

/// Holds `requested` (if any) and says what came of it: the hold to keep
/// for the run's life, and the report.
pub fn hold(requested: Option<u32>) -> (Option<CpuLatencyHold>, PmQosReport) {
    let Some(us) = requested else {
        return (None, PmQosReport::default());
    };
    match CpuLatencyHold::request(us) {
        Ok(h) => (
            Some(h),
            PmQosReport {
                requested_us: Some(us),
                held: true,
                refused: None,
            },
        ),
        Err(why) => (
            None,
            PmQosReport {
                requested_us: Some(us),
                held: false,
                refused: Some(why),
            },
        ),
    }
}

/// The deployment key `cpu_dma_latency_us`: a number of µs, or `"off"`
/// (not held; what a file laid over `sim.toml` writes to undo its 0).
/// A file that leaves the key out gets the default, 0.
pub mod setting {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    #[derive(Serialize, Deserialize)]
    #[serde(untagged)]
    enum Setting {
        Us(u32),
        Word(String),
    }

    /// Writes `None` as `"off"`, so that it survives being laid over a base.
    pub fn serialize<S: Serializer>(v: &Option<u32>, s: S) -> Result<S::Ok, S::Error> {
        match v {
            Some(us) => Setting::Us(*us).serialize(s),
            None => Setting::Word("off".into()).serialize(s),
        }
    }

    /// Reads a number of µs or `"off"`.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<u32>, D::Error> {
        match Setting::deserialize(d) {
            Ok(Setting::Us(us)) => Ok(Some(us)),
            Ok(Setting::Word(w)) if w == "off" => Ok(None),
            _ => Err(serde::de::Error::custom(
                "cpu_dma_latency_us: expected a number of µs (0 to 2147483647) or \"off\"",
            )),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_value_is_written_as_the_kernel_reads_it() {
        let dir = tempfile::tempdir().unwrap();
        let dev = dir.path().join("cpu_dma_latency");
        std::fs::write(&dev, b"").unwrap();
        let h = CpuLatencyHold::request_at(&dev, 7).unwrap();
        assert_eq!(h.us(), 7);
        assert_eq!(std::fs::read(&dev).unwrap(), 7i32.to_ne_bytes());
    }

    #[test]
    fn a_missing_device_and_a_value_out_of_range_are_refused_with_the_reason() {
        let dir = tempfile::tempdir().unwrap();
        let none = dir.path().join("absent");
        let e = CpuLatencyHold::request_at(&none, 0).unwrap_err();
        assert!(e.starts_with("no device"), "{e}");
        let dev = dir.path().join("dev");
        std::fs::write(&dev, b"").unwrap();
        let e = CpuLatencyHold::request_at(&dev, u32::MAX).unwrap_err();
        assert!(e.contains("above the kernel's range"), "{e}");
    }

    #[test]
    fn the_setting_reads_a_number_or_off_and_writes_off_back() {
        #[derive(serde::Serialize, serde::Deserialize, PartialEq, Debug)]
        struct D {
            #[serde(with = "setting", default)]
            cpu_dma_latency_us: Option<u32>,
        }
        let read = |t: &str| toml::from_str::<D>(t).map(|d| d.cpu_dma_latency_us);
        assert_eq!(read("cpu_dma_latency_us = 0").unwrap(), Some(0));
        assert_eq!(read("cpu_dma_latency_us = 50").unwrap(), Some(50));
        assert_eq!(read("cpu_dma_latency_us = \"off\"").unwrap(), None);
        for bad in ["cpu_dma_latency_us = -1", "cpu_dma_latency_us = \"on\""] {
            let e = read(bad).unwrap_err().to_string();
            assert!(e.contains("expected a number of µs"), "{bad}: {e}");
        }
        let off = toml::to_string(&D {
            cpu_dma_latency_us: None,
        })
        .unwrap();
        assert_eq!(off.trim(), "cpu_dma_latency_us = \"off\"");
    }

    #[test]
    fn not_asked_holds_nothing() {
        let (h, r) = hold(None);
        assert!(h.is_none());
        assert_eq!(r, PmQosReport::default());
        assert!(r.summary().starts_with("not asked"));
    }

    #[test]
    fn the_kernel_keeps_the_request_while_it_is_held() {
        // Where the device can be opened (root), the kernel's view of the
        // request is readable back through the same file.
        let Ok(h) = CpuLatencyHold::request(0) else {
            eprintln!("{DEVICE} not writable here: nothing to check");
            return;
        };
        let mut now = [0u8; 4];
        let n = std::io::Read::read(&mut File::open(DEVICE).unwrap(), &mut now).unwrap();
        assert_eq!(n, 4);
        assert_eq!(i32::from_ne_bytes(now), 0, "the effective request");
        drop(h);
    }
}
