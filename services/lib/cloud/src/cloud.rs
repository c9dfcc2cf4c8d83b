//! What every reader gives: a [`Cloud`], or a [`ReadError`] naming the
//! file and the place in it. The point-cloud readers ([`crate::read`]) and
//! the survey readers ([`crate::survey`]) both build on it.

use std::path::PathBuf;

/// A cloud: points (m) in the source's coordinates (the inertial frame for
/// PLY, PCD and XYZ; the survey's CRS for LAS/LAZ and GeoTIFF), in file
/// order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Cloud {
    /// The points [x, y, z] (m).
    pub points: Vec<[f64; 3]>,
    /// Points dropped for a non-finite coordinate (or a GeoTIFF's nodata).
    pub non_finite: usize,
    /// LAS points dropped for their class.
    pub other_class: usize,
    /// LAS points dropped as withheld.
    pub withheld: usize,
    /// The coordinates' CRS (OGC WKT or `EPSG:{code}`) when the file says.
    pub crs: Option<String>,
}

/// Why a cloud could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file could not be opened or read.
    #[error("{path}: {cause}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause (in the message, not chained: it would print twice).
        cause: std::io::Error,
    },
    /// A text line is malformed.
    #[error("{path}: line {line}: {message}")]
    Line {
        /// The file.
        path: PathBuf,
        /// Line number (from 1).
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// The binary body is malformed or truncated.
    #[error("{path}: byte {offset}: {message}")]
    Byte {
        /// The file.
        path: PathBuf,
        /// Byte offset from the start of the file.
        offset: usize,
        /// What is wrong.
        message: String,
    },
    /// The content is wrong (a survey format's decoder said what).
    #[error("{path}: {message}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The format is not known from the extension.
    #[error(
        "{path}: unknown point-cloud format (expected .ply, .pcd, .xyz, .csv, .txt, .las, .laz, \
         .tif or .tiff)"
    )]
    UnknownFormat {
        /// The file.
        path: PathBuf,
    },
}
