//! GeoTIFF elevation rasters, each valid pixel a point (see the module above).

use std::io::{Read, Seek};
use std::path::{Path, PathBuf};

use crate::cloud::ReadError;

use super::*;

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

#[cfg(test)]
mod tests {
    use super::*;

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
