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

use std::io::{Read, Seek};
use std::path::{Path, PathBuf};

use crate::cloud::{Cloud, ReadError};

mod laz_check;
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

/// A batch of every point: coordinates, classes, withheld flags.
type RawBatch<'a> = dyn FnMut(&[[f64; 3]], &[u8], &[bool]) + 'a;

enum LasSource {
    File,
    Bytes(Vec<u8>),
}

/// A LAS or LAZ file, read in batches.
pub struct LasStream {
    path: PathBuf,
    source: LasSource,
    header: las::Header,
    classes: [bool; 256],
    /// Whether `classes` is chosen (given, or by a pass: ground when the
    /// file is classified).
    chosen: bool,
    crs: Option<String>,
}

impl std::fmt::Debug for LasStream {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LasStream")
            .field("path", &self.path)
            .field("points", &self.header.number_of_points())
            .field("crs", &self.crs)
            .finish()
    }
}

fn las_err(path: &Path, e: las::Error) -> ReadError {
    match e {
        las::Error::Io(cause) if cause.kind() == std::io::ErrorKind::UnexpectedEof => {
            invalid(path, format!("the file ends early (truncated?): {cause}"))
        }
        las::Error::Io(cause) => ReadError::Io {
            path: path.to_path_buf(),
            cause,
        },
        e => invalid(path, e.to_string()),
    }
}

impl LasStream {
    /// Opens a LAS/LAZ file (reads its header, and the classes in one pass
    /// when `opts.classes` is `None`).
    pub fn open(path: &Path, opts: &SurveyOptions) -> Result<Self, ReadError> {
        Self::new(path, LasSource::File, opts)
    }

    /// A LAS/LAZ file's bytes.
    pub fn from_bytes(
        path: &Path,
        bytes: Vec<u8>,
        opts: &SurveyOptions,
    ) -> Result<Self, ReadError> {
        Self::new(path, LasSource::Bytes(bytes), opts)
    }

    fn reader(&self) -> Result<las::Reader, ReadError> {
        let path = &self.path;
        guarded(path, || match &self.source {
            LasSource::File => {
                let f = std::fs::File::open(path).map_err(|cause| ReadError::Io {
                    path: path.clone(),
                    cause,
                })?;
                let mut r = std::io::BufReader::with_capacity(1 << 20, f);
                laz_chunks_fit(path, &mut r)?;
                las::Reader::new(r).map_err(|e| las_err(path, e))
            }
            LasSource::Bytes(b) => {
                let mut r = std::io::Cursor::new(b.clone());
                laz_chunks_fit(path, &mut r)?;
                las::Reader::new(r).map_err(|e| las_err(path, e))
            }
        })
    }

    fn new(path: &Path, source: LasSource, opts: &SurveyOptions) -> Result<Self, ReadError> {
        let mut s = Self {
            path: path.to_path_buf(),
            source,
            header: las::Header::default(),
            classes: [true; 256],
            chosen: false,
            crs: None,
        };
        let r = s.reader()?;
        s.header = r.header().clone();
        s.crs = las_crs(&s.header);
        if let Some(list) = &opts.classes {
            s.classes = [false; 256];
            for &c in list {
                s.classes[usize::from(c)] = true;
            }
            s.chosen = true;
        }
        Ok(s)
    }

    /// Chooses the classes when not given: the ground when the file is
    /// classified (some point has a class past 1), else every class.
    fn choose(&mut self, seen: &[bool; 256]) {
        if seen.iter().skip(2).any(|&b| b) {
            self.classes = [false; 256];
            self.classes[usize::from(GROUND)] = true;
        }
        self.chosen = true;
    }

    /// The header's point count.
    pub fn points_in_file(&self) -> u64 {
        self.header.number_of_points()
    }

    /// The classes used: given, or chosen by the first pass (`None`
    /// before it).
    pub fn classes(&self) -> Option<Vec<u8>> {
        self.chosen.then(|| {
            (0..=255u8)
                .filter(|&c| self.classes[usize::from(c)])
                .collect()
        })
    }

    /// Every point (withheld included), in batches: `f(points, classes,
    /// withheld)`.
    fn raw_pass(&self, f: &mut RawBatch<'_>) -> Result<(), ReadError> {
        let mut r = self.reader()?;
        let path = self.path.clone();
        let expected = self.header.number_of_points();
        guarded(&path, || {
            let mut pd = las::PointDataBuilder::new().for_header(r.header()).build();
            let mut read = 0u64;
            // LAZ: enough points a fill for its chunks (50 000 points by
            // default) to be decompressed on every core at once.
            // At most FILL_BYTES of records a fill (the reader sizes its
            // buffer for the fill before reading it: a corrupt record length
            // of 50 000 bytes asked for 3 GB a fill).
            let fill = if r.header().point_format().is_compressed {
                LAZ_BATCH
            } else {
                BATCH
            }
            .min((FILL_BYTES / pd.record_len().max(1)).max(1));
            let mut pts = Vec::with_capacity(fill);
            let mut cls = Vec::with_capacity(fill);
            let mut wh = Vec::with_capacity(fill);
            loop {
                let n = r
                    .fill_points(fill as u64, &mut pd)
                    .map_err(|e| las_err(&path, e))?;
                if n == 0 {
                    break;
                }
                read += n;
                pts.clear();
                cls.clear();
                wh.clear();
                let extended = pd.format().is_extended;
                let flags = pd.raw_bytes().chunks_exact(pd.record_len()).map(|r| {
                    // Withheld: bit 7 of byte 15 (formats 0-5), bit 2 of
                    // the classification flags byte 15 (formats 6-10).
                    if extended {
                        r[15] & 0b100 != 0
                    } else {
                        r[15] & 0x80 != 0
                    }
                });
                for ((((x, y), z), c), w) in pd
                    .x()
                    .zip(pd.y())
                    .zip(pd.z())
                    .zip(pd.classification())
                    .zip(flags)
                {
                    pts.push([x, y, z]);
                    cls.push(c);
                    wh.push(w);
                }
                f(&pts, &cls, &wh);
            }
            if read < expected {
                return Err(invalid(
                    &path,
                    format!("the header says {expected} points, the file holds {read}"),
                ));
            }
            Ok(())
        })
    }
}

fn las_crs(h: &las::Header) -> Option<String> {
    if let Some(w) = h.get_wkt_crs_bytes() {
        let w = String::from_utf8_lossy(w)
            .trim_end_matches('\0')
            .trim()
            .to_string();
        if !w.is_empty() {
            return Some(w);
        }
    }
    let g = h.get_geotiff_crs().ok().flatten()?;
    g.get_projected_crs_geo_key_value()
        .or_else(|| g.get_geodetic_crs_geo_key_value())
        .filter(|&c| c != 0 && c != 32767)
        .map(|c| format!("EPSG:{c}"))
}

impl PointStream for LasStream {
    fn name(&self) -> &Path {
        &self.path
    }
    fn crs(&self) -> Option<&str> {
        self.crs.as_deref()
    }
    fn bounds(&self) -> Option<[f64; 4]> {
        let b = self.header.bounds();
        let v = [b.min.x, b.max.x, b.min.y, b.max.y];
        (v.iter().all(|x| x.is_finite()) && v[0] <= v[1] && v[2] <= v[3]).then_some(v)
    }
    /// The classes still to be chosen are chosen in this same pass: each
    /// class's extent is kept apart and those chosen merged.
    fn extent(&mut self) -> Result<Extent, ReadError> {
        let mut by_class = vec![Extent::new(); 256];
        let mut seen = [false; 256];
        self.raw_pass(&mut |pts, cls, wh| {
            for ((p, &c), &withheld) in pts.iter().zip(cls).zip(wh) {
                seen[usize::from(c)] = true;
                if !withheld {
                    // Only the finite are handed on by a pass.
                    by_class[usize::from(c)].add(p);
                }
            }
        })?;
        if !self.chosen {
            self.choose(&seen);
        }
        let mut e = Extent::new();
        for (c, x) in by_class.iter().enumerate() {
            if self.classes[c] {
                e.merge(x);
            }
        }
        e.given = e.finite;
        Ok(e)
    }
    fn pass(&mut self, f: &mut dyn FnMut(&[[f64; 3]])) -> Result<PassCounts, ReadError> {
        if !self.chosen {
            let mut seen = [false; 256];
            self.raw_pass(&mut |_, classes, _| {
                for &c in classes {
                    seen[usize::from(c)] = true;
                }
            })?;
            self.choose(&seen);
        }
        let mut c = PassCounts::default();
        let mut batch: Vec<[f64; 3]> = Vec::with_capacity(BATCH);
        let classes = self.classes;
        self.raw_pass(&mut |pts, cls, wh| {
            batch.clear();
            for ((p, &class), &withheld) in pts.iter().zip(cls).zip(wh) {
                if withheld {
                    c.withheld += 1;
                } else if !classes[usize::from(class)] {
                    c.other_class += 1;
                } else if !p.iter().all(|v| v.is_finite()) {
                    c.no_data += 1;
                } else {
                    batch.push(*p);
                }
            }
            c.used += batch.len() as u64;
            if !batch.is_empty() {
                f(&batch);
            }
        })?;
        Ok(c)
    }
}

/// A GeoTIFF elevation raster (decoded once: memory ∝ pixels).
#[derive(Debug, Clone)]
pub struct GeoTiff {
    path: PathBuf,
    width: usize,
    height: usize,
    /// Heights (m), row-major from the top row; NaN where nodata.
    z: Vec<f64>,
    /// x, y of pixel (0, 0)'s sample and the step per column and row (m).
    origin: [f64; 2],
    step: [f64; 2],
    crs: Option<String>,
    no_data: u64,
}

const MODEL_PIXEL_SCALE: tiff::tags::Tag = tiff::tags::Tag::ModelPixelScaleTag;
const MODEL_TIEPOINT: tiff::tags::Tag = tiff::tags::Tag::ModelTiepointTag;
const MODEL_TRANSFORMATION: tiff::tags::Tag = tiff::tags::Tag::ModelTransformationTag;
const GEO_KEYS: tiff::tags::Tag = tiff::tags::Tag::GeoKeyDirectoryTag;
const GDAL_NODATA: tiff::tags::Tag = tiff::tags::Tag::GdalNodata;
const GDAL_METADATA: tiff::tags::Tag = tiff::tags::Tag::Unknown(42112);

impl GeoTiff {
    /// Opens and decodes a GeoTIFF file.
    pub fn open(path: &Path) -> Result<Self, ReadError> {
        let f = std::fs::File::open(path).map_err(|cause| ReadError::Io {
            path: path.to_path_buf(),
            cause,
        })?;
        Self::parse(path, std::io::BufReader::new(f))
    }

    /// Decodes a GeoTIFF from any reader (`path` is named in the errors).
    pub fn parse<R: Read + Seek>(path: &Path, r: R) -> Result<Self, ReadError> {
        guarded(path, || Self::decode(path, r))
    }

    fn decode<R: Read + Seek>(path: &Path, r: R) -> Result<Self, ReadError> {
        let terr = |e: tiff::TiffError| invalid(path, format!("not a readable TIFF: {e}"));
        let mut d = tiff::decoder::Decoder::new(r)
            .map_err(terr)?
            .with_limits(tiff::decoder::Limits::default());
        let (w, h) = d.dimensions().map_err(terr)?;
        match d.colortype().map_err(terr)? {
            tiff::ColorType::Gray(_) => {}
            c => {
                return Err(invalid(
                    path,
                    format!("{c:?} pixels: an elevation model has one band"),
                ));
            }
        }
        let tag_f64s =
            |d: &mut tiff::decoder::Decoder<R>, t| -> Result<Option<Vec<f64>>, ReadError> {
                match d.find_tag(t).map_err(terr)? {
                    None => Ok(None),
                    Some(v) => v.into_f64_vec().map(Some).map_err(terr),
                }
            };
        if let Some(m) = tag_f64s(&mut d, MODEL_TRANSFORMATION)?
            && m.len() >= 16
            && (m[1] != 0.0 || m[4] != 0.0)
        {
            return Err(invalid(
                path,
                "a rotated or sheared raster (ModelTransformation): warp it north-up first \
                 (gdalwarp)",
            ));
        }
        let scale = tag_f64s(&mut d, MODEL_PIXEL_SCALE)?
            .ok_or_else(|| invalid(path, "no ModelPixelScale tag: not a georeferenced GeoTIFF"))?;
        let tie = tag_f64s(&mut d, MODEL_TIEPOINT)?
            .ok_or_else(|| invalid(path, "no ModelTiepoint tag: not a georeferenced GeoTIFF"))?;
        if scale.len() < 2 || tie.len() < 6 {
            return Err(invalid(
                path,
                format!(
                    "ModelPixelScale of {} values, ModelTiepoint of {}: expected 3 and 6",
                    scale.len(),
                    tie.len()
                ),
            ));
        }
        let (sx, sy) = (scale[0], scale[1]);
        let finite_tie = tie.iter().take(6).all(|v| v.is_finite());
        if !(sx.is_finite() && sy.is_finite() && sx > 0.0 && sy > 0.0 && finite_tie) {
            return Err(invalid(
                path,
                format!("pixel scale ({sx}, {sy}) m, tie point {:?}", &tie[..6]),
            ));
        }
        let keys = match d.find_tag(GEO_KEYS).map_err(terr)? {
            Some(v) => v
                .into_u64_vec()
                .map_err(terr)?
                .into_iter()
                .map(|k| k as u32)
                .collect(),
            None => Vec::new(),
        };
        let key = |id: u32| -> Option<u32> {
            // Header (4 values), then (id, location, count, value) entries;
            // location 0: the value is inline.
            keys.get(4..)?
                .chunks_exact(4)
                .find(|e| e[0] == id && e[1] == 0)
                .map(|e| e[3])
        };
        // GTRasterTypeGeoKey (1025): 1 PixelIsArea (default), 2 PixelIsPoint.
        let centre = if key(1025) == Some(2) { 0.0 } else { 0.5 };
        let crs = key(3072)
            .or_else(|| key(2048))
            .filter(|&c| c != 0 && c != 32767)
            .map(|c| format!("EPSG:{c}"));
        let nodata = match d.find_tag(GDAL_NODATA).map_err(terr)? {
            Some(_) => {
                let s = d.get_tag_ascii_string(GDAL_NODATA).map_err(terr)?;
                let s = s.trim_end_matches('\0').trim();
                Some(s.parse::<f64>().map_err(|_| {
                    invalid(path, format!("GDAL nodata value {s:?} is not a number"))
                })?)
            }
            None => None,
        };
        let (z_scale, z_offset) = match d.find_tag(GDAL_METADATA).map_err(terr)? {
            Some(_) => gdal_scale_offset(&d.get_tag_ascii_string(GDAL_METADATA).map_err(terr)?),
            None => (1.0, 0.0),
        };
        let (width, height) = (w as usize, h as usize);
        let raw: Vec<f64> = match d.read_image().map_err(terr)? {
            tiff::decoder::DecodingResult::U8(v) => v.into_iter().map(f64::from).collect(),
            tiff::decoder::DecodingResult::U16(v) => v.into_iter().map(f64::from).collect(),
            tiff::decoder::DecodingResult::U32(v) => v.into_iter().map(f64::from).collect(),
            tiff::decoder::DecodingResult::U64(v) => v.into_iter().map(|x| x as f64).collect(),
            tiff::decoder::DecodingResult::I8(v) => v.into_iter().map(f64::from).collect(),
            tiff::decoder::DecodingResult::I16(v) => v.into_iter().map(f64::from).collect(),
            tiff::decoder::DecodingResult::I32(v) => v.into_iter().map(f64::from).collect(),
            tiff::decoder::DecodingResult::I64(v) => v.into_iter().map(|x| x as f64).collect(),
            tiff::decoder::DecodingResult::F16(v) => v.into_iter().map(f64::from).collect(),
            tiff::decoder::DecodingResult::F32(v) => v.into_iter().map(f64::from).collect(),
            tiff::decoder::DecodingResult::F64(v) => v,
        };
        if raw.len() != width * height {
            return Err(invalid(
                path,
                format!("{} samples for {width} × {height} pixels", raw.len()),
            ));
        }
        let mut no_data = 0;
        let z = raw
            .into_iter()
            .map(|v| {
                // GDAL compares nodata in the band's own type: as f64 here,
                // exact for every integer type up to 32 bits and for floats.
                if nodata.is_some_and(|n| v == n || (n.is_nan() && v.is_nan())) || !v.is_finite() {
                    no_data += 1;
                    f64::NAN
                } else {
                    v * z_scale + z_offset
                }
            })
            .collect();
        let (ti, tj, tx, ty) = (tie[0], tie[1], tie[3], tie[4]);
        Ok(Self {
            path: path.to_path_buf(),
            width,
            height,
            z,
            origin: [tx + (centre - ti) * sx, ty - (centre - tj) * sy],
            step: [sx, -sy],
            crs,
            no_data,
        })
    }

    /// Pixels across and down.
    pub fn size(&self) -> [usize; 2] {
        [self.width, self.height]
    }

    /// The sample point of pixel (column, row) (m).
    pub fn pixel_xy(&self, col: usize, row: usize) -> [f64; 2] {
        [
            self.origin[0] + col as f64 * self.step[0],
            self.origin[1] + row as f64 * self.step[1],
        ]
    }
}

/// GDAL's band scale and offset from its metadata XML (band 0).
fn gdal_scale_offset(xml: &str) -> (f64, f64) {
    let item = |role: &str| -> Option<f64> {
        xml.split("<Item ").skip(1).find_map(|it| {
            let (attrs, rest) = it.split_once('>')?;
            let has_role = attrs.contains(&format!("role=\"{role}\""));
            let band0 = !attrs.contains("sample=") || attrs.contains("sample=\"0\"");
            if !(has_role && band0) {
                return None;
            }
            rest.split_once("</Item>")?.0.trim().parse().ok()
        })
    };
    let s = item("scale").filter(|s: &f64| s.is_finite() && *s != 0.0);
    let o = item("offset").filter(|o: &f64| o.is_finite());
    (s.unwrap_or(1.0), o.unwrap_or(0.0))
}

impl PointStream for GeoTiff {
    fn name(&self) -> &Path {
        &self.path
    }
    fn crs(&self) -> Option<&str> {
        self.crs.as_deref()
    }
    fn bounds(&self) -> Option<[f64; 4]> {
        let a = self.pixel_xy(0, 0);
        let b = self.pixel_xy(self.width.max(1) - 1, self.height.max(1) - 1);
        Some([
            a[0].min(b[0]),
            a[0].max(b[0]),
            a[1].min(b[1]),
            a[1].max(b[1]),
        ])
    }
    fn pass(&mut self, f: &mut dyn FnMut(&[[f64; 3]])) -> Result<PassCounts, ReadError> {
        let mut batch = Vec::with_capacity(BATCH.min(self.z.len()));
        let mut used = 0;
        for row in 0..self.height {
            for col in 0..self.width {
                let z = self.z[row * self.width + col];
                if z.is_nan() {
                    continue;
                }
                let [x, y] = self.pixel_xy(col, row);
                batch.push([x, y, z]);
                used += 1;
                if batch.len() == BATCH {
                    f(&batch);
                    batch.clear();
                }
            }
        }
        if !batch.is_empty() {
            f(&batch);
        }
        Ok(PassCounts {
            used,
            no_data: self.no_data,
            ..PassCounts::default()
        })
    }
}

/// What to write into a LAS/LAZ file besides the points.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LasWrite {
    /// Added to every point (m): the survey's coordinates of the local
    /// origin, e.g. a UTM easting and northing.
    pub shift: [f64; 3],
    /// `EPSG:{code}` of a projected CRS, written as GeoTIFF keys (the LAS
    /// 1.2 way; LAS 1.4 readers take it too).
    pub epsg: Option<u16>,
    /// The LAS class of each point (default: all ground, class 2).
    pub classes: Option<Vec<u8>>,
}

/// Writes points as LAS 1.2, point format 0, 1 mm scale, the offset the
/// shift rounded to the metre; LAZ when the path ends in `.laz` (for
/// `rollo terrain sample` and the tests: surveys themselves come from the
/// surveyors' tools).
pub fn write_las(path: &Path, points: &[[f64; 3]], w: &LasWrite) -> Result<(), ReadError> {
    let err = |e: las::Error| las_err(path, e);
    let mut b = las::Builder::from((1, 2));
    b.point_format = las::point::Format::new(0).map_err(err)?;
    b.generating_software = "rollo terrain sample".into();
    let t = |o: f64| las::Transform {
        scale: 0.001,
        offset: o.round(),
    };
    b.transforms = las::Vector {
        x: t(w.shift[0]),
        y: t(w.shift[1]),
        z: t(w.shift[2]),
    };
    if let Some(code) = w.epsg {
        // GeoKeyDirectory: version 1.1.0, 2 keys: GTModelType = projected,
        // ProjectedCSType = the code.
        let keys: [u16; 12] = [1, 1, 0, 2, 1024, 0, 1, 1, 3072, 0, 1, code];
        b.vlrs.push(las::Vlr {
            user_id: "LASF_Projection".into(),
            record_id: 34735,
            description: "GeoTIFF GeoKeyDirectoryTag".into(),
            data: keys.iter().flat_map(|k| k.to_le_bytes()).collect(),
        });
    }
    let header = b.into_header().map_err(err)?;
    let mut out = las::Writer::from_path(path, header).map_err(err)?;
    for (k, p) in points.iter().enumerate() {
        let class = w.classes.as_ref().map_or(GROUND, |c| c[k]);
        out.write_point(las::Point {
            x: p[0] + w.shift[0],
            y: p[1] + w.shift[1],
            z: p[2] + w.shift[2],
            classification: las::point::Classification::new(class).map_err(err)?,
            ..las::Point::default()
        })
        .map_err(err)?;
    }
    out.close().map_err(err)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn written_las_and_laz_read_back_shifted_classified_and_georeferenced() {
        let dir = tempfile::tempdir().unwrap();
        let pts: Vec<[f64; 3]> = (0..500)
            .map(|k| {
                [
                    f64::from(k) * 0.01,
                    f64::from(k % 7) * 0.1,
                    0.25 + f64::from(k) * 1e-3,
                ]
            })
            .collect();
        let classes: Vec<u8> = (0..500).map(|k| if k % 4 == 0 { 5 } else { 2 }).collect();
        for name in ["s.las", "s.laz"] {
            let p = dir.path().join(name);
            let w = LasWrite {
                shift: [500_000.0, 4_100_000.0, 1000.0],
                epsg: Some(32611),
                classes: Some(classes.clone()),
            };
            write_las(&p, &pts, &w).unwrap();
            let c = read(&p, &SurveyOptions::default()).unwrap();
            assert_eq!(c.crs.as_deref(), Some("EPSG:32611"));
            assert_eq!(c.points.len(), 375, "{name}: the ground only");
            assert_eq!(c.other_class, 125);
            let ground: Vec<_> = pts.iter().zip(&classes).filter(|(_, c)| **c == 2).collect();
            for (got, (want, _)) in c.points.iter().zip(ground) {
                for k in 0..3 {
                    let d = got[k] - want[k] - w.shift[k];
                    assert!(d.abs() <= 0.0005 + 1e-9, "{name}: {got:?} vs {want:?}");
                }
            }
        }
    }

    #[test]
    fn gdal_metadata_scale_and_offset() {
        let xml = "<GDALMetadata>\n  <Item name=\"OFFSET\" sample=\"0\" role=\"offset\">2.5</Item>\n  \
                   <Item name=\"SCALE\" sample=\"0\" role=\"scale\">0.01</Item>\n</GDALMetadata>\n";
        assert_eq!(gdal_scale_offset(xml), (0.01, 2.5));
        assert_eq!(
            gdal_scale_offset("<GDALMetadata></GDALMetadata>"),
            (1.0, 0.0)
        );
        // Another band's scale is not band 0's.
        let other = "<Item name=\"SCALE\" sample=\"1\" role=\"scale\">0.5</Item>";
        assert_eq!(gdal_scale_offset(other), (1.0, 0.0));
    }
}
