//! Run records: `trajectory.csv` in the columns of `rollo sim`, and the
//! pose files (`truth.csv`, `estimates.csv`); [`RecordStream`] writes them
//! while the run goes.

mod stream;

pub use stream::{BATCH_ROWS, BATCHES, Overflow, RecordStream, StreamCounts};

use std::io::Write;
use std::path::Path;

use crate::error::FileError;
use rollo_model::simulation::Sample;

/// The columns of `trajectory.csv`, in order (SI units).
/// The last four are the governor's path time and rate (NaN without one)
/// and the plant's contact events at the row (1 = lift-off, slip).
pub const CSV_COLUMNS: [&str; 33] = [
    "t",
    "x_c",
    "y_c",
    "z_c",
    "p_x",
    "p_y",
    "p_z",
    "w_x",
    "w_y",
    "w_z",
    "psi",
    "tau_1",
    "tau_2",
    "tau_3",
    "lambda_n",
    "e_1",
    "e_2",
    "e_3",
    "lambda_t",
    "f_1",
    "f_2",
    "f_3",
    "f_4",
    "f_5",
    "f_6",
    "kappa_max",
    "unalloc_1",
    "unalloc_2",
    "unalloc_3",
    "path_s",
    "path_rate",
    "contact_lost",
    "slip",
];

/// The columns before the governor and contact events were recorded: such
/// files are still read (those four as NaN and 0).
const OLD_COLUMNS: usize = 29;

/// Whether sample time `t` (s) is one of the records' instants, every
/// 10 ms, on a clock of period `period` (s): the rows of `estimates.csv`
/// and `control.csv` fall on the same instants as the plant's.
pub fn is_record_time(t: f64, period: f64) -> bool {
    let every = (0.01 / period).round().max(1.0);
    (t / period).round() % every == 0.0
}

/// A row of a CSV record: the file's columns and how one row prints.
/// [`write_rows`] writes a whole file of them, [`RecordStream`] one row at
/// a time while the run goes.
pub trait CsvRow: Send + 'static {
    /// The header line's columns, in order.
    const COLUMNS: &'static [&'static str];
    /// Prints the row as one line (with its newline).
    ///
    /// # Errors
    /// What the writer returns.
    fn write_row(&self, w: &mut dyn Write) -> std::io::Result<()>;
}

/// Writes `rows` as a whole file at `path`, header first.
///
/// # Errors
/// A [`FileError`] naming `path`.
pub fn write_rows<R: CsvRow>(path: &Path, rows: &[R]) -> Result<(), FileError> {
    let f = std::fs::File::create(path).map_err(FileError::io("creating", path))?;
    let mut w = std::io::BufWriter::new(f);
    let write = |w: &mut std::io::BufWriter<std::fs::File>| -> std::io::Result<()> {
        write_header::<R>(w)?;
        for r in rows {
            r.write_row(w)?;
        }
        w.flush()
    };
    write(&mut w).map_err(FileError::io("writing", path))
}

/// The header line of a file of `R` rows.
fn write_header<R: CsvRow>(w: &mut dyn Write) -> std::io::Result<()> {
    writeln!(w, "{}", R::COLUMNS.join(","))
}

/// Writes samples as `trajectory.csv` rows.
///
/// # Errors
/// A [`FileError`] naming `path`.
pub fn write_csv(path: &Path, samples: &[Sample]) -> Result<(), FileError> {
    write_rows(path, samples)
}

impl CsvRow for Sample {
    const COLUMNS: &'static [&'static str] = &CSV_COLUMNS;

    fn write_row(&self, w: &mut dyn Write) -> std::io::Result<()> {
        let s = self;
        let mut row = vec![
            s.t,
            s.contact.x,
            s.contact.y,
            s.contact.z,
            s.centre.x,
            s.centre.y,
            s.centre.z,
            s.omega.x,
            s.omega.y,
            s.omega.z,
            s.psi,
            s.generalized_force.x,
            s.generalized_force.y,
            s.generalized_force.z,
            s.contact_force.normal,
            s.error.x,
            s.error.y,
            s.error.z,
            s.contact_force.tangential,
        ];
        row.extend(s.thrusts.iter());
        row.push(s.max_curvature);
        row.extend(s.unallocated.iter());
        row.push(s.path_time);
        row.push(s.path_rate);
        use rollo_model::simulation::contact_events as ev;
        row.push(f64::from(u8::from(s.events & ev::CONTACT_LOST != 0)));
        row.push(f64::from(u8::from(s.events & ev::SLIP != 0)));
        // `{:?}` prints the shortest representation that round-trips exactly.
        let line: Vec<String> = row.iter().map(|v| format!("{v:?}")).collect();
        writeln!(w, "{}", line.join(","))
    }
}

/// Reads a `trajectory.csv` back into samples (bit-exact: the writer prints
/// round-trip representations). Errors name the file and line.
pub fn read_csv(path: &Path) -> Result<Vec<Sample>, FileError> {
    use nalgebra::{Vector3, Vector6};
    use rollo_model::dynamics::ContactForce;
    let text = std::fs::read_to_string(path).map_err(FileError::io("reading", path))?;
    let mut lines = text.lines().enumerate();
    let header = lines
        .next()
        .map(|(_, l)| l)
        .ok_or_else(|| FileError::format(path, None, "empty file"))?;
    let columns = if header == CSV_COLUMNS.join(",") {
        CSV_COLUMNS.len()
    } else if header == CSV_COLUMNS[..OLD_COLUMNS].join(",") {
        OLD_COLUMNS
    } else {
        return Err(FileError::format(
            path,
            Some(1),
            format!("unexpected header `{header}`"),
        ));
    };
    let mut out = Vec::new();
    for (i, line) in lines {
        let v: Vec<f64> = line
            .split(',')
            .map(|x| x.parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|e| FileError::format(path, Some(i + 1), e))?;
        if v.len() != columns {
            return Err(FileError::format(
                path,
                Some(i + 1),
                format!("{} values, expected {columns}", v.len()),
            ));
        }
        let extra = |k: usize, default: f64| v.get(OLD_COLUMNS + k).copied().unwrap_or(default);
        use rollo_model::simulation::contact_events as ev;
        let events = if extra(2, 0.0) != 0.0 {
            ev::CONTACT_LOST
        } else {
            0
        } | if extra(3, 0.0) != 0.0 { ev::SLIP } else { 0 };
        let normal = v[14];
        let tangential = v[18];
        out.push(Sample {
            t: v[0],
            contact: Vector3::new(v[1], v[2], v[3]),
            centre: Vector3::new(v[4], v[5], v[6]),
            omega: Vector3::new(v[7], v[8], v[9]),
            psi: v[10],
            generalized_force: Vector3::new(v[11], v[12], v[13]),
            error: Vector3::new(v[15], v[16], v[17]),
            contact_force: ContactForce {
                lambda: Vector3::zeros(),
                normal,
                tangential,
            },
            thrusts: Vector6::from_column_slice(&v[19..25]),
            max_curvature: v[25],
            unallocated: Vector3::new(v[26], v[27], v[28]),
            path_time: extra(0, f64::NAN),
            path_rate: extra(1, f64::NAN),
            events,
        });
    }
    Ok(out)
}

/// One row of `truth.csv` (the plant) or `estimates.csv` (the estimator):
/// the pose and rates at a sample time, for comparing the two.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PoseRow {
    /// Sample time (s).
    pub t: f64,
    /// Centre r_P (m, inertial).
    pub centre: [f64; 3],
    /// Orientation [w, x, y, z], body → inertial.
    pub q: [f64; 4],
    /// ω (rad/s, inertial).
    pub omega: [f64; 3],
    /// Contact-point velocity [ẋ_C, ẏ_C] (m/s, inertial).
    pub contact_velocity: [f64; 2],
}

/// The columns of a pose file.
pub const POSE_COLUMNS: [&str; 13] = [
    "t", "p_x", "p_y", "p_z", "q_w", "q_x", "q_y", "q_z", "w_x", "w_y", "w_z", "v_x", "v_y",
];

/// Writes pose rows as CSV.
///
/// # Errors
/// A [`FileError`] naming `path`.
pub fn write_poses(path: &Path, rows: &[PoseRow]) -> Result<(), FileError> {
    write_rows(path, rows)
}

impl CsvRow for PoseRow {
    const COLUMNS: &'static [&'static str] = &POSE_COLUMNS;

    fn write_row(&self, w: &mut dyn Write) -> std::io::Result<()> {
        let r = self;
        let v: Vec<String> = std::iter::once(r.t)
            .chain(r.centre)
            .chain(r.q)
            .chain(r.omega)
            .chain(r.contact_velocity)
            .map(|x| format!("{x:e}"))
            .collect();
        writeln!(w, "{}", v.join(","))
    }
}

/// Reads a file written by [`write_poses`]; errors name the file and line.
pub fn read_poses(path: &Path) -> Result<Vec<PoseRow>, FileError> {
    let text = std::fs::read_to_string(path).map_err(FileError::io("reading", path))?;
    let mut lines = text.lines().enumerate();
    match lines.next() {
        Some((_, h)) if h == POSE_COLUMNS.join(",") => {}
        _ => {
            return Err(FileError::format(path, Some(1), "not a pose file header"));
        }
    }
    lines
        .map(|(i, line)| {
            let v: Vec<f64> = line
                .split(',')
                .map(str::parse)
                .collect::<Result<_, _>>()
                .map_err(|e| FileError::format(path, Some(i + 1), e))?;
            if v.len() != POSE_COLUMNS.len() {
                return Err(FileError::format(
                    path,
                    Some(i + 1),
                    format!("{} values, expected {}", v.len(), POSE_COLUMNS.len()),
                ));
            }
            Ok(PoseRow {
                t: v[0],
                centre: [v[1], v[2], v[3]],
                q: [v[4], v[5], v[6], v[7]],
                omega: [v[8], v[9], v[10]],
                contact_velocity: [v[11], v[12]],
            })
        })
        .collect()
}
