//! Survey terrain: LAS 1.0–1.4 and LAZ point clouds (the `las` crate, with
//! `laz`) and GeoTIFF elevation rasters (the `tiff` crate).
//!
//! **LAS/LAZ.** Coordinates have the header's scale and offset applied
//! (f64: a projected x of 500 000 m keeps its millimetres). Withheld points
//! are dropped. Classes: by default the ground (class 2) when the file is
//! classified (some point has a class other than 0 "never classified" or
//! 1 "unassigned"), every point when it is not; any other set by
//! [`SurveyOptions::classes`]. The CRS is the WKT of the LASF_Projection
//! VLR (record 2112), else `EPSG:{code}` of its GeoTIFF keys.
//!
//! **GeoTIFF.** One band of any integer or float type, stripped or tiled,
//! any compression the `tiff` crate reads; a north-up grid from
//! ModelTiepoint + ModelPixelScale (a ModelTransformation with rotation is
//! refused, named); PixelIsArea (the default: a value at the pixel's
//! centre) or PixelIsPoint; GDAL's nodata (tag 42113) honoured; GDAL's
//! band scale and offset (its metadata tag 42112) applied. Each valid
//! pixel is a point. The CRS is `EPSG:{code}` of its projected or
//! geographic key.
//!
//! Both are read as a [`PointStream`]: in batches, as many passes as a fit
//! needs, with the memory of one batch. Every error names the file.

use std::path::{Path, PathBuf};

use crate::cloud::{Cloud, ReadError};

mod geotiff;
mod las_stream;
mod las_write;
mod laz_check;
pub use geotiff::GeoTiff;
pub use las_stream::LasStream;
pub use las_write::{LasWrite, write_las};
use laz_check::laz_chunks_fit;

/// The LAS class of ground points.
pub const GROUND: u8 = 2;

/// Points per batch of a pass.
pub const BATCH: usize = 1 << 16;
/// Points a fill from a LAZ file (its chunks decompressed in parallel).
pub const LAZ_BATCH: usize = 1 << 19;

/// Most bytes of point records a fill reads at once (64 MiB: a whole
/// [`LAZ_BATCH`] of records up to 128 bytes, more than any point format's
/// with a few extra bytes).
const FILL_BYTES: usize = 64 << 20;

/// How to read a survey.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct SurveyOptions {
    /// The LAS classes to use; `None`: ground when the file is classified,
    /// else every point.
    pub classes: Option<Vec<u8>>,
}

/// What a pass over a survey saw.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PassCounts {
    /// Points handed on.
    pub used: u64,
    /// Points of another class.
    pub other_class: u64,
    /// Withheld points (LAS) dropped.
    pub withheld: u64,
    /// Nodata pixels (GeoTIFF) and non-finite coordinates dropped.
    pub no_data: u64,
}

/// Points that can be read in batches, more than once: the input of a
/// streaming fit, whose memory then grows with the map, not the points.
pub trait PointStream {
    /// The file (or other source) read, for messages.
    fn name(&self) -> &Path;
    /// The CRS of the coordinates (OGC WKT or `EPSG:{code}`), if the
    /// source says.
    fn crs(&self) -> Option<&str>;
    /// The bounding box [x_min, x_max, y_min, y_max] (m, source
    /// coordinates) if known without a pass (a LAS header's); a bound, not
    /// necessarily tight once classes are filtered.
    fn bounds(&self) -> Option<[f64; 4]>;
    /// One pass: `f` on every used point, in batches of at most
    /// [`LAZ_BATCH`] ([`BATCH`] but from LAZ).
    fn pass(&mut self, f: &mut dyn FnMut(&[[f64; 3]])) -> Result<PassCounts, ReadError>;
    /// One pass for the points' count and bounding box (by default with
    /// [`Self::pass`]; a LAS file whose classes are still to be chosen
    /// chooses them in the same pass).
    fn extent(&mut self) -> Result<Extent, ReadError> {
        let mut e = Extent::new();
        self.pass(&mut |batch| {
            e.given += batch.len();
            for p in batch {
                e.add(p);
            }
        })?;
        Ok(e)
    }
}

/// What a pass saw of the points' extent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Extent {
    /// Points handed on.
    pub given: usize,
    /// Those with finite coordinates.
    pub finite: usize,
    /// Their bounding box [x_min, x_max, y_min, y_max] (m, source
    /// coordinates; infinite when there are none).
    pub bbox: [f64; 4],
    /// Their heights' range [z_min, z_max] (m; likewise).
    pub z: [f64; 2],
}

impl Extent {
    /// No points yet.
    pub fn new() -> Self {
        Self {
            given: 0,
            finite: 0,
            bbox: [
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
            ],
            z: [f64::INFINITY, f64::NEG_INFINITY],
        }
    }

    /// Counts a point handed on (`given` is the caller's), taking it into
    /// the box when finite.
    #[inline]
    pub fn add(&mut self, p: &[f64; 3]) {
        if p.iter().all(|v| v.is_finite()) {
            self.finite += 1;
            self.bbox[0] = self.bbox[0].min(p[0]);
            self.bbox[1] = self.bbox[1].max(p[0]);
            self.bbox[2] = self.bbox[2].min(p[1]);
            self.bbox[3] = self.bbox[3].max(p[1]);
            self.z[0] = self.z[0].min(p[2]);
            self.z[1] = self.z[1].max(p[2]);
        }
    }

    /// Both extents together.
    pub fn merge(&mut self, o: &Extent) {
        self.given += o.given;
        self.finite += o.finite;
        self.bbox[0] = self.bbox[0].min(o.bbox[0]);
        self.bbox[1] = self.bbox[1].max(o.bbox[1]);
        self.bbox[2] = self.bbox[2].min(o.bbox[2]);
        self.bbox[3] = self.bbox[3].max(o.bbox[3]);
        self.z[0] = self.z[0].min(o.z[0]);
        self.z[1] = self.z[1].max(o.z[1]);
    }
}

impl Default for Extent {
    fn default() -> Self {
        Self::new()
    }
}

/// Points already in memory.
#[derive(Debug, Clone)]
pub struct InMemory<'a> {
    /// The points (m).
    pub points: &'a [[f64; 3]],
    /// Their CRS.
    pub crs: Option<String>,
    /// Named in messages.
    pub name: PathBuf,
}

impl PointStream for InMemory<'_> {
    fn name(&self) -> &Path {
        &self.name
    }
    fn crs(&self) -> Option<&str> {
        self.crs.as_deref()
    }
    fn bounds(&self) -> Option<[f64; 4]> {
        None
    }
    fn pass(&mut self, f: &mut dyn FnMut(&[[f64; 3]])) -> Result<PassCounts, ReadError> {
        for c in self.points.chunks(BATCH) {
            f(c);
        }
        Ok(PassCounts {
            used: self.points.len() as u64,
            ..PassCounts::default()
        })
    }
}

fn invalid(path: &Path, message: impl Into<String>) -> ReadError {
    ReadError::Invalid {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

/// Whether `path` names a survey format (`.las`, `.laz`, `.tif`, `.tiff`).
pub fn is_survey(path: &Path) -> bool {
    matches!(
        path.extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase)
            .as_deref(),
        Some("las" | "laz" | "tif" | "tiff")
    )
}

/// Opens a survey file as a stream (the format by its extension).
pub fn open(path: &Path, opts: &SurveyOptions) -> Result<Box<dyn PointStream>, ReadError> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("las" | "laz") => Ok(Box::new(LasStream::open(path, opts)?)),
        Some("tif" | "tiff") => Ok(Box::new(GeoTiff::open(path)?)),
        _ => Err(ReadError::UnknownFormat {
            path: path.to_path_buf(),
        }),
    }
}

/// Reads every used point of a survey file into memory.
pub fn read(path: &Path, opts: &SurveyOptions) -> Result<Cloud, ReadError> {
    let mut s = open(path, opts)?;
    collect(s.as_mut())
}

/// Parses the bytes of a survey file (the format by the extension of
/// `path`, which the errors name).
pub fn parse(path: &Path, bytes: &[u8], opts: &SurveyOptions) -> Result<Cloud, ReadError> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let mut s: Box<dyn PointStream> = match ext.as_deref() {
        Some("las" | "laz") => Box::new(LasStream::from_bytes(path, bytes.to_vec(), opts)?),
        Some("tif" | "tiff") => Box::new(GeoTiff::parse(path, std::io::Cursor::new(bytes))?),
        _ => {
            return Err(ReadError::UnknownFormat {
                path: path.to_path_buf(),
            });
        }
    };
    collect(s.as_mut())
}

fn collect(s: &mut dyn PointStream) -> Result<Cloud, ReadError> {
    let mut points = Vec::new();
    let c = s.pass(&mut |b| points.extend_from_slice(b))?;
    Ok(Cloud {
        points,
        non_finite: c.no_data as usize,
        other_class: c.other_class as usize,
        withheld: c.withheld as usize,
        crs: s.crs().map(str::to_string),
    })
}

/// Parses arbitrary bytes as a survey (byte 0 picks LAS, LAZ or GeoTIFF)
/// and panics where a reader accepts what it must not: the body of the
/// `survey` fuzz target (`fuzz/`) and of its regression test.
#[doc(hidden)]
pub fn exercise(data: &[u8]) -> Option<Cloud> {
    let (&which, bytes) = data.split_first()?;
    let name = ["f.las", "f.laz", "f.tif"][usize::from(which) % 3];
    let c = parse(Path::new(name), bytes, &SurveyOptions::default()).ok()?;
    assert!(c.points.iter().flatten().all(|v| v.is_finite()));
    Some(c)
}

/// Runs a third-party decoder, turning a panic on malformed input into an
/// error naming the file (the decoders are not all panic-free on
/// arbitrary bytes, and a bad file must not take the process down).
fn guarded<T>(path: &Path, f: impl FnOnce() -> Result<T, ReadError>) -> Result<T, ReadError> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)).unwrap_or_else(|p| {
        let why = p
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| p.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "the decoder failed".into());
        Err(invalid(path, format!("malformed: {why}")))
    })
}
