//! PCD: ASCII and binary; the points' x, y, z.

use std::path::Path;

use super::{Cloud, ReadError, Scalar, byte_err, header_lines, line_err, push};

pub(super) fn parse_pcd(path: &Path, bytes: &[u8]) -> Result<Cloud, ReadError> {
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
