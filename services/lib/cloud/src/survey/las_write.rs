//! Writing LAS and LAZ files (`rollo terrain sample --format las|laz`).

use std::path::Path;

use super::las_stream::las_err;
use crate::cloud::ReadError;

use super::*;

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
}
