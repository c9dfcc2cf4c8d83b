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

#[derive(Debug)]
enum PlyProperty {
    Scalar(Scalar, String),
    List(Scalar, Scalar),
}

#[derive(Debug)]
struct PlyElement {
    name: String,
    count: usize,
    header_line: usize,
    properties: Vec<PlyProperty>,
}

fn parse_ply(path: &Path, bytes: &[u8]) -> Result<Cloud, ReadError> {
    let magic = bytes.split(|&b| b == b'\n').next().unwrap_or_default();
    if magic.trim_ascii() != b"ply" {
        return Err(line_err(path, 1, "not a PLY file (no `ply` magic line)"));
    }
    let (lines, body) = header_lines(path, bytes, |l| l.trim() == "end_header")?;
    let mut format = None;
    let mut elements: Vec<PlyElement> = Vec::new();
    for (i, line) in lines.iter().enumerate().skip(1) {
        let n = i + 1;
        let t: Vec<&str> = line.split_whitespace().collect();
        match t.as_slice() {
            [] | ["comment", ..] | ["obj_info", ..] | ["end_header"] => {}
            ["format", f, _version] => {
                format = Some(match *f {
                    "ascii" => None,
                    "binary_little_endian" => Some(false),
                    "binary_big_endian" => Some(true),
                    other => return Err(line_err(path, n, format!("unknown format `{other}`"))),
                })
            }
            ["element", name, count] => elements.push(PlyElement {
                name: name.to_string(),
                count: count
                    .parse()
                    .map_err(|_| line_err(path, n, format!("element count `{count}`")))?,
                header_line: n,
                properties: Vec::new(),
            }),
            ["property", "list", ct, it, _name] => {
                let (Some(c), Some(e)) = (Scalar::ply(ct), Scalar::ply(it)) else {
                    return Err(line_err(path, n, format!("list types `{ct} {it}`")));
                };
                elements
                    .last_mut()
                    .ok_or_else(|| line_err(path, n, "property before any element"))?
                    .properties
                    .push(PlyProperty::List(c, e));
            }
            ["property", ty, name] => {
                let s = Scalar::ply(ty)
                    .ok_or_else(|| line_err(path, n, format!("property type `{ty}`")))?;
                elements
                    .last_mut()
                    .ok_or_else(|| line_err(path, n, "property before any element"))?
                    .properties
                    .push(PlyProperty::Scalar(s, name.to_string()));
            }
            _ => {
                return Err(line_err(
                    path,
                    n,
                    format!("unexpected header line `{line}`"),
                ));
            }
        }
    }
    let format = format.ok_or_else(|| line_err(path, 2, "no `format` line"))?;
    let vi = elements
        .iter()
        .position(|e| e.name == "vertex")
        .ok_or_else(|| line_err(path, lines.len(), "no `element vertex`"))?;
    let v = &elements[vi];
    let index = |axis: &str| {
        v.properties
            .iter()
            .position(|p| matches!(p, PlyProperty::Scalar(_, n) if n == axis))
            .ok_or_else(|| {
                line_err(
                    path,
                    v.header_line,
                    format!("the vertex element has no scalar property `{axis}`"),
                )
            })
    };
    let axes = [index("x")?, index("y")?, index("z")?];
    let mut cloud = Cloud {
        points: Vec::with_capacity(v.count.min(bytes.len() / 3 + 1)),
        ..Cloud::default()
    };
    match format {
        None => {
            // ASCII: one element per line after the header.
            let text = std::str::from_utf8(&bytes[body..]).map_err(|e| {
                byte_err(path, body + e.valid_up_to(), "the ASCII body is not text")
            })?;
            let mut rows = text
                .lines()
                .enumerate()
                .map(|(k, l)| (lines.len() + k + 1, l))
                .filter(|(_, l)| !l.trim().is_empty());
            for e in &elements[..=vi] {
                for k in 0..e.count {
                    let (n, row) = rows.next().ok_or_else(|| {
                        line_err(
                            path,
                            lines.len() + 1,
                            format!("the file ends at {} {} of {}", e.name, k, e.count),
                        )
                    })?;
                    if e.name != "vertex" {
                        continue;
                    }
                    let vals: Vec<&str> = row.split_whitespace().collect();
                    let get = |a: usize| -> Result<f64, ReadError> {
                        let s = vals.get(a).ok_or_else(|| {
                            line_err(path, n, format!("{} values, vertex needs more", vals.len()))
                        })?;
                        s.parse::<f64>()
                            .map_err(|_| line_err(path, n, format!("`{s}` is not a number")))
                    };
                    push(&mut cloud, [get(axes[0])?, get(axes[1])?, get(axes[2])?]);
                }
            }
        }
        Some(big) => {
            let mut at = body;
            for e in &elements[..=vi] {
                let fixed: Option<usize> = e
                    .properties
                    .iter()
                    .map(|p| match p {
                        PlyProperty::Scalar(s, _) => Some(s.size()),
                        PlyProperty::List(..) => None,
                    })
                    .sum();
                for k in 0..e.count {
                    let truncated = || {
                        byte_err(
                            path,
                            bytes.len(),
                            format!("the file ends inside {} {} of {}", e.name, k, e.count),
                        )
                    };
                    if e.name != "vertex" {
                        at = skip_ply_element(e, bytes, at, big, fixed).ok_or_else(truncated)?;
                        continue;
                    }
                    let mut vals = [0.0; 3];
                    for (pi, p) in e.properties.iter().enumerate() {
                        match p {
                            PlyProperty::Scalar(s, _) => {
                                let b = bytes.get(at..at + s.size()).ok_or_else(truncated)?;
                                if let Some(a) = axes.iter().position(|&x| x == pi) {
                                    vals[a] = s.decode(b, big);
                                }
                                at += s.size();
                            }
                            PlyProperty::List(c, it) => {
                                let b = bytes.get(at..at + c.size()).ok_or_else(truncated)?;
                                let n = c.decode(b, big);
                                if !(0.0..1e9).contains(&n) {
                                    return Err(byte_err(path, at, format!("list length {n}")));
                                }
                                at += c.size() + n as usize * it.size();
                            }
                        }
                    }
                    push(&mut cloud, vals);
                }
            }
        }
    }
    Ok(cloud)
}

/// The offset after one element that is not the vertex; `None` if truncated.
fn skip_ply_element(
    e: &PlyElement,
    bytes: &[u8],
    mut at: usize,
    big: bool,
    fixed: Option<usize>,
) -> Option<usize> {
    if let Some(n) = fixed {
        return (at + n <= bytes.len()).then_some(at + n);
    }
    for p in &e.properties {
        match p {
            PlyProperty::Scalar(s, _) => at += s.size(),
            PlyProperty::List(c, it) => {
                let n = c.decode(bytes.get(at..at + c.size())?, big);
                if !(0.0..1e9).contains(&n) {
                    return None;
                }
                at += c.size() + n as usize * it.size();
            }
        }
    }
    (at <= bytes.len()).then_some(at)
}

fn parse_pcd(path: &Path, bytes: &[u8]) -> Result<Cloud, ReadError> {
    let (lines, body) = header_lines(path, bytes, |l| l.trim_start().starts_with("DATA"))?;
    let mut fields: Vec<String> = Vec::new();
    let mut sizes: Vec<usize> = Vec::new();
    let mut types: Vec<String> = Vec::new();
    let mut counts: Vec<usize> = Vec::new();
    let mut points: Option<usize> = None;
    let mut data = "";
    for (i, line) in lines.iter().enumerate() {
        let n = i + 1;
        let t: Vec<&str> = line.split_whitespace().collect();
        let nums = |t: &[&str]| -> Result<Vec<usize>, ReadError> {
            t.iter()
                .map(|v| {
                    v.parse()
                        .map_err(|_| line_err(path, n, format!("`{v}` is not a count")))
                })
                .collect()
        };
        match t.split_first() {
            None => {}
            Some((k, _)) if k.starts_with('#') => {}
            Some((&"VERSION", _)) | Some((&"VIEWPOINT", _)) => {}
            Some((&"WIDTH", _)) | Some((&"HEIGHT", _)) => {
                nums(&t[1..])?;
            }
            Some((&"FIELDS", rest)) => fields = rest.iter().map(|s| s.to_string()).collect(),
            Some((&"SIZE", rest)) => sizes = nums(rest)?,
            Some((&"TYPE", rest)) => types = rest.iter().map(|s| s.to_string()).collect(),
            Some((&"COUNT", rest)) => counts = nums(rest)?,
            Some((&"POINTS", rest)) => {
                points = Some(
                    *nums(rest)?
                        .first()
                        .ok_or_else(|| line_err(path, n, "POINTS without a count"))?,
                )
            }
            Some((&"DATA", rest)) => data = rest.first().copied().unwrap_or(""),
            Some((k, _)) => return Err(line_err(path, n, format!("unknown header key `{k}`"))),
        }
    }
    let data_line = lines.len();
    if counts.is_empty() {
        counts = vec![1; fields.len()];
    }
    if sizes.len() != fields.len() || types.len() != fields.len() || counts.len() != fields.len() {
        return Err(line_err(
            path,
            data_line,
            format!(
                "FIELDS ({}), SIZE ({}), TYPE ({}) and COUNT ({}) differ in length",
                fields.len(),
                sizes.len(),
                types.len(),
                counts.len()
            ),
        ));
    }
    let scalars: Vec<Scalar> = types
        .iter()
        .zip(&sizes)
        .map(|(t, &s)| {
            Scalar::pcd(t, s)
                .ok_or_else(|| line_err(path, data_line, format!("TYPE {t} with SIZE {s}")))
        })
        .collect::<Result<_, _>>()?;
    let npoints = points.ok_or_else(|| line_err(path, data_line, "no POINTS line"))?;
    // Column of each value in a record, and byte offset of each field.
    let col = |axis: &str| -> Result<usize, ReadError> {
        let f = fields
            .iter()
            .position(|f| f == axis)
            .ok_or_else(|| line_err(path, data_line, format!("no field `{axis}`")))?;
        Ok(f)
    };
    let axes = [col("x")?, col("y")?, col("z")?];
    let mut cloud = Cloud {
        points: Vec::with_capacity(npoints.min(bytes.len() / 3 + 1)),
        ..Cloud::default()
    };
    match data {
        "ascii" => {
            let text = std::str::from_utf8(&bytes[body..]).map_err(|e| {
                byte_err(path, body + e.valid_up_to(), "the ASCII body is not text")
            })?;
            let value_index: Vec<usize> = counts
                .iter()
                .scan(0, |acc, &c| {
                    let start = *acc;
                    *acc += c;
                    Some(start)
                })
                .collect();
            let mut seen = 0;
            for (k, row) in text.lines().enumerate() {
                let n = data_line + k + 1;
                if row.trim().is_empty() {
                    continue;
                }
                if seen == npoints {
                    return Err(line_err(
                        path,
                        n,
                        format!("more than POINTS = {npoints} rows"),
                    ));
                }
                let vals: Vec<&str> = row.split_whitespace().collect();
                let get = |f: usize| -> Result<f64, ReadError> {
                    let s = vals.get(value_index[f]).ok_or_else(|| {
                        line_err(
                            path,
                            n,
                            format!("{} values, too few for the fields", vals.len()),
                        )
                    })?;
                    s.parse::<f64>()
                        .map_err(|_| line_err(path, n, format!("`{s}` is not a number")))
                };
                push(&mut cloud, [get(axes[0])?, get(axes[1])?, get(axes[2])?]);
                seen += 1;
            }
            if seen < npoints {
                return Err(line_err(
                    path,
                    data_line + text.lines().count(),
                    format!("{seen} rows, POINTS says {npoints}"),
                ));
            }
        }
        "binary" => {
            let offsets: Vec<usize> = sizes
                .iter()
                .zip(&counts)
                .scan(0, |acc, (&s, &c)| {
                    let start = *acc;
                    *acc += s * c;
                    Some(start)
                })
                .collect();
            let record: usize = sizes.iter().zip(&counts).map(|(s, c)| s * c).sum();
            let need = body + npoints * record;
            if bytes.len() < need {
                return Err(byte_err(
                    path,
                    bytes.len(),
                    format!(
                        "the file ends inside point {} of {npoints} ({record}-byte records from byte {body})",
                        (bytes.len() - body) / record.max(1)
                    ),
                ));
            }
            for k in 0..npoints {
                let r = body + k * record;
                let v = |f: usize| {
                    let o = r + offsets[f];
                    scalars[f].decode(&bytes[o..o + scalars[f].size()], false)
                };
                push(&mut cloud, [v(axes[0]), v(axes[1]), v(axes[2])]);
            }
        }
        "binary_compressed" => {
            return Err(line_err(
                path,
                data_line,
                "DATA binary_compressed is not supported: convert with `pcl_convert_pcd_ascii_binary IN OUT 1`",
            ));
        }
        other => return Err(line_err(path, data_line, format!("DATA `{other}`"))),
    }
    Ok(cloud)
}

fn parse_xyz(path: &Path, bytes: &[u8]) -> Result<Cloud, ReadError> {
    let text = std::str::from_utf8(bytes).map_err(|e| {
        let line = bytes[..e.valid_up_to()]
            .iter()
            .filter(|&&b| b == b'\n')
            .count()
            + 1;
        line_err(path, line, "not text (UTF-8)")
    })?;
    let split = |l: &str| -> Vec<String> {
        l.split(|c: char| c == ',' || c == ';' || c.is_whitespace())
            .filter(|s| !s.is_empty())
            .map(str::to_string)
            .collect()
    };
    let mut axes = [0usize, 1, 2];
    let mut cloud = Cloud::default();
    let mut first = true;
    for (k, line) in text.lines().enumerate() {
        let n = k + 1;
        let l = line.trim();
        if l.is_empty() || l.starts_with('#') || l.starts_with("//") {
            continue;
        }
        let t = split(l);
        if first {
            first = false;
            if t.iter().any(|s| s.parse::<f64>().is_err()) {
                // A header: find the columns named x, y, z.
                let find = |a: &str| {
                    t.iter()
                        .position(|s| s.eq_ignore_ascii_case(a))
                        .ok_or_else(|| line_err(path, n, format!("header without a column `{a}`")))
                };
                axes = [find("x")?, find("y")?, find("z")?];
                continue;
            }
        }
        let get = |a: usize| -> Result<f64, ReadError> {
            let s = t
                .get(a)
                .ok_or_else(|| line_err(path, n, format!("{} values, need x, y, z", t.len())))?;
            s.parse::<f64>()
                .map_err(|_| line_err(path, n, format!("`{s}` is not a number")))
        };
        push(&mut cloud, [get(axes[0])?, get(axes[1])?, get(axes[2])?]);
    }
    Ok(cloud)
}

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
