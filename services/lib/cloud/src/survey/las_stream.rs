//! LAS 1.0–1.4 and LAZ point clouds, read in batches (see the module above).

use std::path::{Path, PathBuf};

use crate::cloud::ReadError;

use super::*;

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

pub(super) fn las_err(path: &Path, e: las::Error) -> ReadError {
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
