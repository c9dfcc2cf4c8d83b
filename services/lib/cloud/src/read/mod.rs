//! Point-cloud readers: PLY (ASCII, binary little and big endian), PCD
//! (ASCII, binary) and plain XYZ/CSV.
//!
//! Only the vertices' x, y, z are read (any numeric type); other properties
//! and elements are skipped. Points with a non-finite coordinate (PCD's
//! "no return" NaNs) are dropped and counted. Every error names the file and
//! the line (text) or byte offset (binary), and none panics.
//!
//! The crates that read these formats (`pcd-rs`, `ply-rs`) report body
//! errors without the position in the file; for three coordinates the
//! formats are small enough to read here with exact positions.

use std::path::Path;

pub use crate::cloud::{Cloud, ReadError};

mod pcd;
mod ply;
mod write;
mod xyz;

use pcd::parse_pcd;
use ply::parse_ply;
pub use write::{CloudFormat, write_cloud};
use xyz::parse_xyz;

/// Reads a cloud, the format chosen by the extension (`.ply`, `.pcd`,
/// `.xyz`/`.csv`/`.txt`, and the survey formats `.las`/`.laz`/`.tif`/`.tiff`
/// with [`crate::survey`]'s default classes).
pub fn read_cloud(path: &Path) -> Result<Cloud, ReadError> {
    if crate::survey::is_survey(path) {
        return crate::survey::read(path, &crate::survey::SurveyOptions::default());
    }
    let bytes = std::fs::read(path).map_err(|cause| ReadError::Io {
        path: path.to_path_buf(),
        cause,
    })?;
    parse_cloud(path, &bytes)
}

/// Parses the bytes of a cloud file, the format chosen by the extension of
/// `path` (which the errors name).
pub fn parse_cloud(path: &Path, bytes: &[u8]) -> Result<Cloud, ReadError> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("ply") => parse_ply(path, bytes),
        Some("pcd") => parse_pcd(path, bytes),
        Some("xyz" | "csv" | "txt") => parse_xyz(path, bytes),
        Some("las" | "laz" | "tif" | "tiff") => {
            crate::survey::parse(path, bytes, &crate::survey::SurveyOptions::default())
        }
        _ => Err(ReadError::UnknownFormat {
            path: path.to_path_buf(),
        }),
    }
}

/// Parses arbitrary bytes as a cloud (byte 0 picks PLY, PCD, XYZ or CSV)
/// and panics where a reader accepts what it must not: the body of the
/// `cloud` fuzz target (`fuzz/`) and of its regression test. An accepted
/// cloud holds finite points only. Returns the cloud when one was read.
#[doc(hidden)]
pub fn exercise(data: &[u8]) -> Option<Cloud> {
    let (&which, bytes) = data.split_first()?;
    let name = ["f.ply", "f.pcd", "f.xyz", "f.csv"][usize::from(which) % 4];
    let c = parse_cloud(Path::new(name), bytes).ok()?;
    assert!(c.points.iter().flatten().all(|v| v.is_finite()));
    Some(c)
}

/// A scalar type of PLY or PCD.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    I64,
    U64,
    F32,
    F64,
}

impl Scalar {
    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::I64 | Scalar::U64 | Scalar::F64 => 8,
        }
    }

    fn ply(name: &str) -> Option<Self> {
        Some(match name {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    fn pcd(kind: &str, size: usize) -> Option<Self> {
        Some(match (kind, size) {
            ("I", 1) => Scalar::I8,
            ("U", 1) => Scalar::U8,
            ("I", 2) => Scalar::I16,
            ("U", 2) => Scalar::U16,
            ("I", 4) => Scalar::I32,
            ("U", 4) => Scalar::U32,
            ("I", 8) => Scalar::I64,
            ("U", 8) => Scalar::U64,
            ("F", 4) => Scalar::F32,
            ("F", 8) => Scalar::F64,
            _ => return None,
        })
    }

    /// The value at `b` (exactly `size()` bytes).
    fn decode(self, b: &[u8], big: bool) -> f64 {
        macro_rules! num {
            ($t:ty) => {{
                let a = b.try_into().expect("caller passes size() bytes");
                (if big {
                    <$t>::from_be_bytes(a)
                } else {
                    <$t>::from_le_bytes(a)
                }) as f64
            }};
        }
        match self {
            Scalar::I8 => num!(i8),
            Scalar::U8 => num!(u8),
            Scalar::I16 => num!(i16),
            Scalar::U16 => num!(u16),
            Scalar::I32 => num!(i32),
            Scalar::U32 => num!(u32),
            Scalar::I64 => num!(i64),
            Scalar::U64 => num!(u64),
            Scalar::F32 => num!(f32),
            Scalar::F64 => num!(f64),
        }
    }
}

/// Splits the header off: the text lines up to and including `end`
/// (`end_header` or the `DATA` line), and the body's byte offset.
fn header_lines<'a>(
    path: &Path,
    bytes: &'a [u8],
    is_end: impl Fn(&str) -> bool,
) -> Result<(Vec<&'a str>, usize), ReadError> {
    let mut lines = Vec::new();
    let mut start = 0;
    while start < bytes.len() {
        let end = bytes[start..]
            .iter()
            .position(|&b| b == b'\n')
            .map_or(bytes.len(), |p| start + p);
        let line = std::str::from_utf8(&bytes[start..end]).map_err(|_| ReadError::Line {
            path: path.to_path_buf(),
            line: lines.len() + 1,
            message: "header line is not text".into(),
        })?;
        let line = line.trim_end_matches('\r');
        lines.push(line);
        start = end + 1;
        if is_end(line) {
            return Ok((lines, start.min(bytes.len())));
        }
    }
    Err(ReadError::Line {
        path: path.to_path_buf(),
        line: lines.len(),
        message: "the header does not end".into(),
    })
}

fn line_err(path: &Path, line: usize, message: impl Into<String>) -> ReadError {
    ReadError::Line {
        path: path.to_path_buf(),
        line,
        message: message.into(),
    }
}

fn byte_err(path: &Path, offset: usize, message: impl Into<String>) -> ReadError {
    ReadError::Byte {
        path: path.to_path_buf(),
        offset,
        message: message.into(),
    }
}

fn push(cloud: &mut Cloud, p: [f64; 3]) {
    if p.iter().all(|v| v.is_finite()) {
        cloud.points.push(p);
    } else {
        cloud.non_finite += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pts() -> Vec<[f64; 3]> {
        vec![[0.0, 1.0, 2.0], [-1.5, 2.25, 0.125], [3.0, -4.0, 5.5]]
    }

    #[test]
    fn every_written_format_reads_back() {
        let dir = tempfile::tempdir().unwrap();
        for (name, ext) in [
            ("ply", "ply"),
            ("ply-binary", "ply"),
            ("pcd", "pcd"),
            ("pcd-binary", "pcd"),
            ("xyz", "xyz"),
        ] {
            let p = dir.path().join(format!("{name}.{ext}"));
            write_cloud(&p, &pts(), CloudFormat::from_name(name).unwrap()).unwrap();
            let c = read_cloud(&p).unwrap();
            assert_eq!(c.points, pts(), "{name}");
        }
    }

    fn read_str(name: &str, body: &[u8]) -> Result<Cloud, ReadError> {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join(name);
        std::fs::write(&p, body).unwrap();
        read_cloud(&p)
    }

    #[test]
    fn ply_with_other_properties_faces_and_float32_big_endian() {
        let mut b = b"ply\nformat binary_big_endian 1.0\nelement vertex 2\nproperty float x\nproperty uchar red\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n".to_vec();
        for (x, y, z) in [(1.0f32, 2.0f32, 3.0f32), (4.0, 5.0, 6.0)] {
            b.extend(x.to_be_bytes());
            b.push(7);
            b.extend(y.to_be_bytes());
            b.extend(z.to_be_bytes());
        }
        b.push(3);
        for i in 0..3i32 {
            b.extend(i.to_be_bytes());
        }
        let c = read_str("a.ply", &b).unwrap();
        assert_eq!(c.points, vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]);
    }

    #[test]
    fn pcd_nan_points_are_dropped_and_counted() {
        let c = read_str(
            "a.pcd",
            b"VERSION .7\nFIELDS x y z rgb\nSIZE 4 4 4 4\nTYPE F F F U\nCOUNT 1 1 1 1\nWIDTH 3\nHEIGHT 1\nPOINTS 3\nDATA ascii\n1 2 3 0\nnan nan nan 0\n4 5 6 9\n",
        )
        .unwrap();
        assert_eq!(c.points, vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]);
        assert_eq!(c.non_finite, 1);
    }

    #[test]
    fn csv_with_a_header_finds_its_columns() {
        let c = read_str("a.csv", b"id,z,y,x\n1,3,2,1\n2,6,5,4\n").unwrap();
        assert_eq!(c.points, vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]);
    }

    /// Malformed files: each error names the file and the line or byte.
    #[test]
    fn malformed_files_name_the_line_or_byte() {
        let cases: [(&str, &[u8], &str); 9] = [
            ("a.xyz", b"1 2 3\n4 five 6\n", "a.xyz: line 2: `five` is not a number"),
            ("a.xyz", b"1 2 3\n4 5\n", "a.xyz: line 2: 2 values, need x, y, z"),
            ("a.ply", b"plx\n", "a.ply: line 1: not a PLY file"),
            (
                "a.ply",
                b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n",
                "a.ply: line 8: the file ends at vertex 1 of 2",
            ),
            (
                "a.ply",
                b"ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n\x00\x00\x80\x3f",
                "a.ply: byte 119: the file ends inside vertex 0 of 2",
            ),
            (
                "a.ply",
                b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n1 2\n",
                "a.ply: line 3: the vertex element has no scalar property `z`",
            ),
            (
                "a.pcd",
                b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 2\nDATA binary\n\x00\x00",
                "a.pcd: byte 58: the file ends inside point 0 of 2",
            ),
            (
                "a.pcd",
                b"FIELDS x y z\nSIZE 4 4\nTYPE F F F\nPOINTS 1\nDATA ascii\n1 2 3\n",
                "a.pcd: line 5: FIELDS (3), SIZE (2), TYPE (3) and COUNT (3) differ in length",
            ),
            ("a.e57", b"", "a.e57: unknown point-cloud format"),
        ];
        for (name, body, want) in cases {
            let e = read_str(name, body).unwrap_err().to_string();
            let tail = e.rsplit('/').next().unwrap();
            assert!(tail.starts_with(want), "{name}: got `{e}`, want `{want}`");
        }
    }
}
