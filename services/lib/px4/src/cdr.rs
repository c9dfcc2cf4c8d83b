//! XCDR1 (plain CDR) little-endian, as Fast DDS and the uXRCE-DDS agent
//! write PX4's messages: every primitive aligned to its own size, counted
//! from the start of the serialized body (after the 4-byte encapsulation
//! header), fixed arrays without a length, `bool` one byte (0 or 1).

use thiserror::Error;

/// Why a sample's bytes are not the message they claim to be.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum CdrError {
    /// The body ended before the message did.
    #[error("{ty}: {len} bytes where the layout needs {need}")]
    Short {
        /// The message type.
        ty: &'static str,
        /// The body's length (bytes).
        len: usize,
        /// The layout's length (bytes).
        need: usize,
    },
    /// More bytes after the message than the 0–3 bytes of padding DDS may add.
    #[error("{ty}: {len} bytes where the layout has {need} (another release's layout?)")]
    Long {
        /// The message type.
        ty: &'static str,
        /// The body's length (bytes).
        len: usize,
        /// The layout's length (bytes).
        need: usize,
    },
    /// A `bool` byte other than 0 or 1.
    #[error("{ty}: field `{field}` is a bool of value {value}")]
    Bool {
        /// The message type.
        ty: &'static str,
        /// The field.
        field: &'static str,
        /// The byte found.
        value: u8,
    },
}

/// Reads a body field by field.
#[derive(Debug)]
pub struct Reader<'a> {
    ty: &'static str,
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    /// A reader of `bytes`, the body of a `ty` sample.
    pub fn new(ty: &'static str, bytes: &'a [u8]) -> Self {
        Self { ty, bytes, at: 0 }
    }

    fn take<const N: usize>(&mut self) -> Result<[u8; N], CdrError> {
        let start = self.at.next_multiple_of(N);
        let end = start + N;
        let Some(b) = self.bytes.get(start..end) else {
            return Err(CdrError::Short {
                ty: self.ty,
                len: self.bytes.len(),
                need: end,
            });
        };
        self.at = end;
        Ok(b.try_into().expect("N bytes"))
    }

    /// A `uint8`.
    pub fn u8(&mut self) -> Result<u8, CdrError> {
        Ok(self.take::<1>()?[0])
    }
    /// An `int8`.
    pub fn i8(&mut self) -> Result<i8, CdrError> {
        Ok(i8::from_le_bytes(self.take()?))
    }
    /// A `uint16`.
    pub fn u16(&mut self) -> Result<u16, CdrError> {
        Ok(u16::from_le_bytes(self.take()?))
    }
    /// A `uint32`.
    pub fn u32(&mut self) -> Result<u32, CdrError> {
        Ok(u32::from_le_bytes(self.take()?))
    }
    /// An `int32`.
    pub fn i32(&mut self) -> Result<i32, CdrError> {
        Ok(i32::from_le_bytes(self.take()?))
    }
    /// A `uint64`.
    pub fn u64(&mut self) -> Result<u64, CdrError> {
        Ok(u64::from_le_bytes(self.take()?))
    }
    /// A `float32`.
    pub fn f32(&mut self) -> Result<f32, CdrError> {
        Ok(f32::from_le_bytes(self.take()?))
    }
    /// A `float64`.
    pub fn f64(&mut self) -> Result<f64, CdrError> {
        Ok(f64::from_le_bytes(self.take()?))
    }
    /// A `bool`, refused unless 0 or 1.
    pub fn bool(&mut self, field: &'static str) -> Result<bool, CdrError> {
        match self.u8()? {
            0 => Ok(false),
            1 => Ok(true),
            value => Err(CdrError::Bool {
                ty: self.ty,
                field,
                value,
            }),
        }
    }
    /// A `float32[N]`.
    pub fn f32s<const N: usize>(&mut self) -> Result<[f32; N], CdrError> {
        let mut out = [0.0; N];
        for o in &mut out {
            *o = self.f32()?;
        }
        Ok(out)
    }

    /// The end of the message: what is left must be DDS's padding to 4 bytes.
    pub fn finish(self) -> Result<(), CdrError> {
        let rest = self.bytes.len() - self.at;
        if rest > 3 || (!self.bytes.len().is_multiple_of(4) && rest != 0) {
            return Err(CdrError::Long {
                ty: self.ty,
                len: self.bytes.len(),
                need: self.at,
            });
        }
        Ok(())
    }
}

/// Writes a body field by field.
#[derive(Debug, Default)]
pub struct Writer {
    bytes: Vec<u8>,
}

impl Writer {
    /// An empty body.
    pub fn new() -> Self {
        Self::default()
    }

    fn put<const N: usize>(&mut self, b: [u8; N]) {
        let start = self.bytes.len().next_multiple_of(N);
        self.bytes.resize(start, 0);
        self.bytes.extend_from_slice(&b);
    }

    /// A `uint8`.
    pub fn u8(&mut self, v: u8) {
        self.put([v]);
    }
    /// An `int8`.
    pub fn i8(&mut self, v: i8) {
        self.put(v.to_le_bytes());
    }
    /// A `uint16`.
    pub fn u16(&mut self, v: u16) {
        self.put(v.to_le_bytes());
    }
    /// A `uint32`.
    pub fn u32(&mut self, v: u32) {
        self.put(v.to_le_bytes());
    }
    /// An `int32`.
    pub fn i32(&mut self, v: i32) {
        self.put(v.to_le_bytes());
    }
    /// A `uint64`.
    pub fn u64(&mut self, v: u64) {
        self.put(v.to_le_bytes());
    }
    /// A `float32`.
    pub fn f32(&mut self, v: f32) {
        self.put(v.to_le_bytes());
    }
    /// A `float64`.
    pub fn f64(&mut self, v: f64) {
        self.put(v.to_le_bytes());
    }
    /// A `bool`.
    pub fn bool(&mut self, v: bool) {
        self.u8(u8::from(v));
    }
    /// A `float32[N]`.
    pub fn f32s(&mut self, v: &[f32]) {
        for x in v {
            self.f32(*x);
        }
    }
    /// The body (no trailing padding: the DDS layer adds its own).
    pub fn into_bytes(self) -> Vec<u8> {
        self.bytes
    }
}

/// The 4-byte encapsulation header of an XCDR1 little-endian payload
/// (`CDR_LE`, options 0), as RTPS puts it before the body.
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn primitives_are_aligned_to_their_size_from_the_body_start() {
        let mut w = Writer::new();
        w.u8(1);
        w.u64(2);
        w.u16(3);
        w.f32(4.0);
        let b = w.into_bytes();
        assert_eq!(b.len(), 8 + 8 + 2 + 2 + 4);
        let mut r = Reader::new("t", &b);
        assert_eq!(r.u8().unwrap(), 1);
        assert_eq!(r.u64().unwrap(), 2);
        assert_eq!(r.u16().unwrap(), 3);
        assert_eq!(r.f32().unwrap(), 4.0);
        r.finish().unwrap();
    }

    #[test]
    fn short_long_and_bad_bool_bodies_are_refused() {
        let mut r = Reader::new("t", &[0; 4]);
        assert!(matches!(r.u64(), Err(CdrError::Short { need: 8, .. })));
        let mut r = Reader::new("t", &[0; 12]);
        r.u32().unwrap();
        assert!(matches!(r.finish(), Err(CdrError::Long { .. })));
        let mut r = Reader::new("t", &[2]);
        assert!(matches!(r.bool("f"), Err(CdrError::Bool { value: 2, .. })));
        // Up to 3 bytes of DDS padding to a multiple of 4 are accepted.
        let mut r = Reader::new("t", &[1, 0, 0, 0]);
        r.u8().unwrap();
        r.finish().unwrap();
    }
}
