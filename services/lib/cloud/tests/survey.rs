//! The survey readers on files written by the tools surveys come from
//! (`tests/data/survey/make.py`: laspy with lazrs, GDAL through rasterio),
//! checked against what those tools said the files hold (`manifest.json`).

use std::path::{Path, PathBuf};

use rollo_cloud::read::{ReadError, read_cloud};
use rollo_cloud::survey::{self, SurveyOptions};

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/survey")
        .join(name)
}

fn manifest() -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(data("manifest.json")).unwrap()).unwrap()
}

fn vec3(v: &serde_json::Value) -> [f64; 3] {
    let a: Vec<f64> = v
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    [a[0], a[1], a[2]]
}

fn close(a: [f64; 3], b: [f64; 3]) -> bool {
    a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-9)
}

#[test]
fn las_and_laz_by_laspy_read_with_scale_offset_classes_and_crs() {
    let m = manifest();
    for name in [
        "las12-unclassified.las",
        "las14-classified.las",
        "las14-classified.laz",
        "las12-classified.laz",
    ] {
        let want = &m[name];
        let c = read_cloud(&data(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        let n = want["points"].as_u64().unwrap() as usize;
        let ground = want["ground"].as_u64().unwrap() as usize;
        if ground > 0 {
            // Classified: the ground only by default, the rest counted.
            assert_eq!(c.points.len(), ground, "{name}");
            assert_eq!(c.other_class, n - ground, "{name}");
            let first = vec3(&want["first_ground"]);
            assert!(close(c.points[0], first), "{name}: {:?}", c.points[0]);
        } else {
            // Unclassified (class 0): every point.
            assert_eq!(c.points.len(), n, "{name}");
            let first = vec3(&want["first"]);
            assert!(close(c.points[0], first), "{name}: {:?}", c.points[0]);
        }
        // Scale and offset applied: the projected coordinates, to the mm.
        let sum: f64 = c.points.iter().map(|p| p[2]).sum();
        assert!(
            (sum - want["sum_z_ground"].as_f64().unwrap()).abs() < 1e-6,
            "{name}"
        );
        for p in &c.points {
            assert!((500_000.0..500_010.0).contains(&p[0]), "{name}: {p:?}");
            assert!((4_100_000.0..4_100_010.0).contains(&p[1]), "{name}: {p:?}");
        }
        // The WKT of the file's CRS VLR, when it has one.
        match want["crs"].as_str() {
            Some(_) => {
                let crs = c.crs.as_deref().unwrap_or_else(|| panic!("{name}: no CRS"));
                assert!(
                    crs.contains("UTM zone 11N") && crs.contains("32611"),
                    "{name}: {crs}"
                );
            }
            None => assert_eq!(c.crs, None, "{name}"),
        }
    }
    // Other classes by choice: vegetation and roofs, not the ground.
    let opts = SurveyOptions {
        classes: Some(vec![5, 6]),
    };
    let c = survey::read(&data("las14-classified.laz"), &opts).unwrap();
    let want = &m["las14-classified.laz"];
    let n = want["points"].as_u64().unwrap() as usize;
    assert_eq!(
        c.points.len(),
        n - want["ground"].as_u64().unwrap() as usize
    );
}

#[test]
fn geotiffs_by_gdal_read_with_nodata_scale_and_pixel_centres() {
    let m = manifest();
    for name in ["dem-float32.tif", "dem-int16-cm.tif"] {
        let want = &m[name];
        let c = read_cloud(&data(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        let (w, h) = (
            want["width"].as_u64().unwrap(),
            want["height"].as_u64().unwrap(),
        );
        let valid = want["valid"].as_u64().unwrap() as usize;
        assert_eq!(c.points.len(), valid, "{name}");
        assert_eq!(
            c.non_finite,
            (w * h) as usize - valid,
            "{name}: nodata counted"
        );
        let z_scale = want["z_scale"].as_f64().unwrap();
        let sum: f64 = c.points.iter().map(|p| p[2]).sum();
        let want_sum = want["sum_z"].as_f64().unwrap() * z_scale;
        assert!(
            (sum - want_sum).abs() < 1e-6 * want_sum.abs(),
            "{name}: {sum} vs {want_sum}"
        );
        // Pixel (0, 0) is nodata: the first point is pixel (1, 0)'s centre.
        let p01 = vec3(&want["pixel_0_1"]);
        let first = c.points[0];
        assert!(
            (first[0] - p01[0]).abs() < 1e-9 && (first[1] - p01[1]).abs() < 1e-9,
            "{first:?}"
        );
        assert!(
            (first[2] - p01[2] * z_scale).abs() < 1e-9,
            "{name}: {first:?}"
        );
        // The surface the file samples: z = 100 + 0.1 u + 0.05 v².
        for p in &c.points {
            let (u, v) = (p[0] - 500_000.0, p[1] - 4_100_000.0);
            let z = 100.0 + 0.1 * u + 0.05 * v * v;
            // Rounded to the centimetre in the integer file.
            assert!((p[2] - z).abs() < 0.006, "{name}: {p:?} vs {z}");
        }
        assert_eq!(c.crs.as_deref(), Some("EPSG:32611"), "{name}");
    }
}

#[test]
fn damaged_survey_files_name_the_file_and_never_panic() {
    let dir = tempfile::tempdir().unwrap();
    for name in [
        "las14-classified.las",
        "las14-classified.laz",
        "dem-float32.tif",
    ] {
        let good = std::fs::read(data(name)).unwrap();
        // Truncated at every 97th byte, and with bytes flipped through the
        // file: an error naming the file, or (a flip in the data) a cloud of
        // finite points; never a panic.
        let mut errors = 0;
        for cut in (0..good.len()).step_by(97) {
            let p = dir.path().join(format!("cut-{cut}-{name}"));
            std::fs::write(&p, &good[..cut]).unwrap();
            match read_cloud(&p) {
                Err(e) => {
                    errors += 1;
                    assert!(e.to_string().contains(&format!("cut-{cut}-{name}")), "{e}");
                }
                Ok(c) => assert!(c.points.iter().flatten().all(|v| v.is_finite())),
            }
        }
        assert!(errors > good.len() / 97 / 2, "{name}: {errors} errors");
        for at in (0..good.len()).step_by(31) {
            let mut bad = good.clone();
            bad[at] ^= 0xA5;
            let r = std::panic::catch_unwind(|| {
                survey::parse(Path::new(name), &bad, &SurveyOptions::default())
            });
            match r.unwrap_or_else(|_| panic!("{name}: byte {at} flipped: a panic")) {
                Err(e) => assert!(e.to_string().starts_with(name), "{e}"),
                Ok(c) => assert!(c.points.iter().flatten().all(|v| v.is_finite())),
            }
        }
    }
    // Not a survey at all.
    let p = dir.path().join("notes.las");
    std::fs::write(&p, "these are not points\n").unwrap();
    let e = read_cloud(&p).unwrap_err();
    assert!(matches!(e, ReadError::Invalid { .. }), "{e:?}");
    assert!(e.to_string().contains("notes.las"), "{e}");
    let p = dir.path().join("photo.tif");
    std::fs::write(&p, &std::fs::read(data("dem-float32.tif")).unwrap()[..8]).unwrap();
    assert!(
        read_cloud(&p)
            .unwrap_err()
            .to_string()
            .contains("photo.tif")
    );
}

#[test]
fn a_laz_chunk_table_longer_than_its_file_is_refused_before_it_is_read() {
    // The decoder reserves 16 bytes a chunk for the count the file gives
    // before reading one: 4·10⁹ asked for 64 GB, and the process aborted
    // (found by the `survey` fuzz target; no unwinding catches it).
    let name = "las14-classified.laz";
    let mut bad = std::fs::read(data(name)).unwrap();
    let u32_at = |b: &[u8], k: usize| u32::from_le_bytes(b[k..k + 4].try_into().unwrap());
    let points_at = u32_at(&bad, 96) as usize;
    let table = i64::from_le_bytes(bad[points_at..points_at + 8].try_into().unwrap()) as usize;
    let chunks = u32_at(&bad, table + 4);
    assert!((1..100).contains(&chunks), "{chunks} chunks in the fixture");
    bad[table + 4..table + 8].copy_from_slice(&0xFFFF_FFF0u32.to_le_bytes());
    let e = survey::parse(Path::new(name), &bad, &SurveyOptions::default()).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.starts_with(name) && msg.contains("4294967280 chunks"),
        "{msg}"
    );
    // On disk too, and the good file still reads.
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("chunks.laz");
    std::fs::write(&p, &bad).unwrap();
    assert!(
        read_cloud(&p)
            .unwrap_err()
            .to_string()
            .contains("chunks.laz")
    );
    assert!(read_cloud(&data(name)).is_ok());
}

#[test]
fn a_laz_layer_larger_than_its_chunk_is_refused_before_it_is_read() {
    // LAS 1.4 LAZ (point format 6, layered): each chunk is its first point
    // raw, a point count and a size a layer; the decoder reserved the size
    // given (up to 4 GB a layer) before reading it.
    let name = "las14-classified.laz";
    let mut bad = std::fs::read(data(name)).unwrap();
    assert_eq!(bad[104] & 0x3f, 6, "point format 6");
    let points_at = u32::from_le_bytes(bad[96..100].try_into().unwrap()) as usize;
    let record = u16::from_le_bytes(bad[105..107].try_into().unwrap()) as usize;
    let first_layer = points_at + 8 + record + 4;
    bad[first_layer..first_layer + 4].copy_from_slice(&0xFFFF_FFF0u32.to_le_bytes());
    let msg = survey::parse(Path::new(name), &bad, &SurveyOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        msg.starts_with(name) && msg.contains("chunk 0's layers hold"),
        "{msg}"
    );
}

#[test]
fn the_extent_pass_chooses_the_classes_as_a_pass_would() {
    use rollo_cloud::survey::{LasStream, PointStream};
    for name in [
        "las12-unclassified.las",
        "las14-classified.las",
        "las12-classified.laz",
    ] {
        // The first pass is the extent's: it chooses the classes too
        // (one decode of the file, not a class scan and then a pass).
        let mut s = LasStream::open(&data(name), &SurveyOptions::default()).unwrap();
        assert_eq!(s.classes(), None, "{name}");
        let e = s.extent().unwrap();
        let want = if manifest()[name]["ground"].as_u64().unwrap() > 0 {
            vec![2]
        } else {
            (0..=255).collect()
        };
        assert_eq!(s.classes(), Some(want), "{name}");
        // The same points as a fresh stream's pass hands on.
        let c = read_cloud(&data(name)).unwrap();
        assert_eq!(
            (e.given, e.finite),
            (c.points.len(), c.points.len()),
            "{name}"
        );
        let mut b = [
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        for p in &c.points {
            b = [
                b[0].min(p[0]),
                b[1].max(p[0]),
                b[2].min(p[1]),
                b[3].max(p[1]),
            ];
        }
        assert_eq!(e.bbox, b, "{name}");
        // Given classes are kept.
        let opts = SurveyOptions {
            classes: Some(vec![1, 2]),
        };
        let s = LasStream::open(&data(name), &opts).unwrap();
        assert_eq!(s.classes(), Some(vec![1, 2]), "{name}");
    }
}
