//! Latency histograms (HdrHistogram, ns resolution, 3 significant digits)
//! and their `.hgrm` percentile files.
//!
//! ```
//! use rollo_runtime::histogram::Latency;
//! let mut h = Latency::new();
//! for v in 1..=1000u64 { h.record_ns(v * 1000); }
//! let s = h.summary();
//! assert!((s.p50_us - 500.0).abs() < 1.0);
//! assert!((s.max_us - 1000.0).abs() < 1.0);
//! ```

use std::io::Write;
use std::path::Path;

use hdrhistogram::Histogram;
use serde::{Deserialize, Serialize};

/// Percentiles of one histogram (µs).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Percentiles {
    /// Median (µs).
    #[serde(rename = "p50")]
    pub p50_us: f64,
    /// 99th percentile (µs).
    #[serde(rename = "p99")]
    pub p99_us: f64,
    /// 99.9th percentile (µs).
    #[serde(rename = "p999")]
    pub p999_us: f64,
    /// 99.99th percentile (µs).
    #[serde(rename = "p9999")]
    pub p9999_us: f64,
    /// Maximum (µs).
    #[serde(rename = "max")]
    pub max_us: f64,
    /// Number of values.
    pub count: u64,
}

/// A latency histogram in ns, 1 ns to 10 s, 3 significant digits. Recording
/// never allocates.
#[derive(Debug, Clone)]
pub struct Latency {
    h: Histogram<u64>,
    /// Values above the range, clamped to it (count).
    pub clamped: u64,
}

impl Default for Latency {
    fn default() -> Self {
        Self::new()
    }
}

impl Latency {
    /// An empty histogram.
    pub fn new() -> Self {
        Self {
            h: Histogram::new_with_bounds(1, 10_000_000_000, 3).expect("valid bounds"),
            clamped: 0,
        }
    }

    /// Records one value (ns); 0 is recorded as 1 ns.
    pub fn record_ns(&mut self, v: u64) {
        let v = v.max(1);
        if self.h.record(v).is_err() {
            self.clamped += 1;
            self.h.saturating_record(v);
        }
    }

    /// Number of values.
    pub fn len(&self) -> u64 {
        self.h.len()
    }

    /// True when nothing was recorded.
    pub fn is_empty(&self) -> bool {
        self.h.is_empty()
    }

    /// The percentiles (µs).
    pub fn summary(&self) -> Percentiles {
        if self.h.is_empty() {
            return Percentiles::default();
        }
        let q = |p: f64| self.h.value_at_quantile(p) as f64 / 1000.0;
        Percentiles {
            p50_us: q(0.5),
            p99_us: q(0.99),
            p999_us: q(0.999),
            p9999_us: q(0.9999),
            max_us: self.h.max() as f64 / 1000.0,
            count: self.h.len(),
        }
    }

    /// Merges another histogram into this one.
    pub fn add(&mut self, other: &Latency) {
        let _ = self.h.add(&other.h);
        self.clamped += other.clamped;
    }

    /// The values as (value ns, count) pairs of the recorded buckets, for
    /// transport between processes.
    pub fn to_pairs(&self) -> Vec<(u64, u64)> {
        self.h
            .iter_recorded()
            .map(|v| (v.value_iterated_to(), v.count_at_value()))
            .collect()
    }

    /// The inverse of [`Latency::to_pairs`].
    pub fn from_pairs(pairs: &[(u64, u64)]) -> Self {
        let mut l = Self::new();
        for &(v, c) in pairs {
            let _ = l.h.record_n(v.max(1), c);
        }
        l
    }

    /// (1/(1 − p), value µs) points of the percentile distribution, for plots.
    pub fn percentile_curve(&self) -> Vec<(f64, f64)> {
        if self.h.is_empty() {
            return Vec::new();
        }
        self.h
            .iter_quantiles(5)
            .map(|v| {
                (
                    v.quantile_iterated_to(),
                    v.value_iterated_to() as f64 / 1000.0,
                )
            })
            .filter(|(p, _)| *p < 1.0)
            .map(|(p, v)| ((1.0 / (1.0 - p)).min(1e6), v.max(1e-3)))
            .chain(std::iter::once((1e6, self.h.max() as f64 / 1000.0)))
            .collect()
    }

    /// Writes the HdrHistogram percentile distribution (`.hgrm`), values in
    /// µs, in the format of HdrHistogram's `outputPercentileDistribution`.
    pub fn write_hgrm(&self, path: &Path) -> Result<(), crate::error::FileError> {
        use crate::error::FileError;
        let f = std::fs::File::create(path).map_err(FileError::io("creating", path))?;
        self.write_hgrm_to(std::io::BufWriter::new(f))
            .map_err(FileError::io("writing", path))
    }

    fn write_hgrm_to(&self, mut w: impl Write) -> std::io::Result<()> {
        writeln!(
            w,
            "{:>12} {:>14} {:>10} {:>14}\n",
            "Value", "Percentile", "TotalCount", "1/(1-Percentile)"
        )?;
        if !self.h.is_empty() {
            for v in self.h.iter_quantiles(5) {
                let p = v.quantile_iterated_to();
                let value = v.value_iterated_to() as f64 / 1000.0;
                let total = v.count_since_last_iteration();
                let _ = total;
                let cum = (p * self.h.len() as f64).round() as u64;
                if p < 1.0 {
                    writeln!(
                        w,
                        "{value:>12.3} {p:>14.12} {cum:>10} {:>14.2}",
                        1.0 / (1.0 - p)
                    )?;
                } else {
                    writeln!(w, "{value:>12.3} {p:>14.12} {cum:>10}")?;
                }
            }
        }
        let mean = self.h.mean() / 1000.0;
        let sd = self.h.stdev() / 1000.0;
        writeln!(w, "#[Mean    = {mean:>12.3}, StdDeviation   = {sd:>12.3}]")?;
        writeln!(
            w,
            "#[Max     = {:>12.3}, Total count    = {:>12}]",
            self.h.max() as f64 / 1000.0,
            self.h.len()
        )?;
        writeln!(
            w,
            "#[Buckets = {:>12}, SubBuckets     = {:>12}]",
            self.h.buckets(),
            self.h.distinct_values()
        )?;
        w.flush()?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hgrm_file_has_the_standard_shape_and_round_trips() {
        let mut h = Latency::new();
        for v in 0..10_000u64 {
            h.record_ns(1_000 + (v * 7919) % 50_000);
        }
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.hgrm");
        h.write_hgrm(&p).unwrap();
        let text = std::fs::read_to_string(&p).unwrap();
        assert!(text.starts_with("       Value     Percentile TotalCount 1/(1-Percentile)"));
        assert!(text.contains("#[Max     ="));
        assert!(text.contains("Total count    =        10000"));
        let back = Latency::from_pairs(&h.to_pairs());
        assert_eq!(back.summary(), h.summary());
    }
}
