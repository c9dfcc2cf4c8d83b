//! PLY: ASCII, binary little and big endian; the vertices' x, y, z.

use std::path::Path;

use super::{Cloud, ReadError, Scalar, byte_err, header_lines, line_err, push};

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

pub(super) fn parse_ply(path: &Path, bytes: &[u8]) -> Result<Cloud, ReadError> {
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
