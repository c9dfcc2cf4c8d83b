//! Plain XYZ/CSV: x y z per line, whitespace or comma separated.

use std::path::Path;

use super::{Cloud, ReadError, line_err, push};

pub(super) fn parse_xyz(path: &Path, bytes: &[u8]) -> Result<Cloud, ReadError> {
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
