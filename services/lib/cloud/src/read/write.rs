//! The cloud writer (for `rollo terrain sample` and the tests).

use std::path::Path;

/// How [`write_cloud`] encodes a file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CloudFormat {
    /// PLY, ASCII.
    PlyAscii,
    /// PLY, binary little endian (float64).
    PlyBinary,
    /// PCD, ASCII.
    PcdAscii,
    /// PCD, binary (float64).
    PcdBinary,
    /// Whitespace-separated x y z per line.
    Xyz,
}

impl CloudFormat {
    /// The format from a name: ply, ply-binary, pcd, pcd-binary, xyz.
    pub fn from_name(name: &str) -> Option<Self> {
        Some(match name {
            "ply" => Self::PlyAscii,
            "ply-binary" => Self::PlyBinary,
            "pcd" => Self::PcdAscii,
            "pcd-binary" => Self::PcdBinary,
            "xyz" => Self::Xyz,
            _ => return None,
        })
    }
}

/// Writes a cloud (for `rollo terrain sample` and the tests).
pub fn write_cloud(path: &Path, points: &[[f64; 3]], format: CloudFormat) -> std::io::Result<()> {
    use std::io::Write;
    let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
    let n = points.len();
    match format {
        CloudFormat::PlyAscii | CloudFormat::PlyBinary => {
            let f = if format == CloudFormat::PlyAscii {
                "ascii"
            } else {
                "binary_little_endian"
            };
            write!(
                w,
                "ply\nformat {f} 1.0\ncomment rollo terrain sample\nelement vertex {n}\nproperty double x\nproperty double y\nproperty double z\nend_header\n"
            )?;
        }
        CloudFormat::PcdAscii | CloudFormat::PcdBinary => {
            let d = if format == CloudFormat::PcdAscii {
                "ascii"
            } else {
                "binary"
            };
            write!(
                w,
                "# .PCD v0.7 - rollo terrain sample\nVERSION 0.7\nFIELDS x y z\nSIZE 8 8 8\nTYPE F F F\nCOUNT 1 1 1\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {d}\n"
            )?;
        }
        CloudFormat::Xyz => writeln!(w, "# x y z (m)")?,
    }
    for p in points {
        match format {
            CloudFormat::PlyBinary | CloudFormat::PcdBinary => {
                for v in p {
                    w.write_all(&v.to_le_bytes())?;
                }
            }
            _ => writeln!(w, "{} {} {}", p[0], p[1], p[2])?,
        }
    }
    w.flush()
}
