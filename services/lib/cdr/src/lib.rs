//! XCDR1 (plain CDR) little-endian, as Fast DDS and the uXRCE-DDS agent
//! write PX4's messages and every ROS 2 RMW writes ROS 2's: every
//! primitive aligned to its own size, counted from the start of the
//! serialized body (after the 4-byte encapsulation header), fixed arrays
//! without a length, `bool` one byte (0 or 1); a sequence (`Vec`) a `u32`
//! element count then its elements; a string a `u32` length that counts
//! its terminating NUL, its UTF-8 bytes, then the NUL.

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
    /// A sequence or string longer than the bytes left could hold, or than
    /// its reader allows.
    #[error("{ty}: field `{field}` claims {claimed} elements (at most {most} here)")]
    Length {
        /// The message type.
        ty: &'static str,
        /// The field.
        field: &'static str,
        /// The length found.
        claimed: u32,
        /// The most it could be.
        most: usize,
    },
    /// A string that is not UTF-8 or not NUL-terminated.
    #[error("{ty}: field `{field}` is not a NUL-terminated UTF-8 string")]
    Text {
        /// The message type.
        ty: &'static str,
        /// The field.
        field: &'static str,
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

/// A field type of PX4's messages, with its XCDR1 encoding.
pub trait Cdr: Sized {
    /// Appends `self` to `w`.
    fn write(&self, w: &mut Writer);
    /// Reads one value of field `field` from `r`.
    fn read(r: &mut Reader<'_>, field: &'static str) -> Result<Self, CdrError>;
}

macro_rules! primitive {
    ($($t:ty),*) => {$(
        impl Cdr for $t {
            fn write(&self, w: &mut Writer) {
                w.put(self.to_le_bytes());
            }
            fn read(r: &mut Reader<'_>, _: &'static str) -> Result<Self, CdrError> {
                Ok(<$t>::from_le_bytes(r.take()?))
            }
        }
    )*};
}
primitive!(u8, i8, u16, u32, i32, u64, f32, f64);

/// One byte, refused unless 0 or 1.
impl Cdr for bool {
    fn write(&self, w: &mut Writer) {
        w.put([u8::from(*self)]);
    }
    fn read(r: &mut Reader<'_>, field: &'static str) -> Result<Self, CdrError> {
        match r.take::<1>()?[0] {
            0 => Ok(false),
            1 => Ok(true),
            value => Err(CdrError::Bool {
                ty: r.ty,
                field,
                value,
            }),
        }
    }
}

/// A fixed array: its elements, no length.
impl<T: Cdr + Copy + Default, const N: usize> Cdr for [T; N] {
    fn write(&self, w: &mut Writer) {
        for x in self {
            x.write(w);
        }
    }
    fn read(r: &mut Reader<'_>, field: &'static str) -> Result<Self, CdrError> {
        let mut out = [T::default(); N];
        for o in &mut out {
            *o = T::read(r, field)?;
        }
        Ok(out)
    }
}

/// A sequence: its element count (`u32`), then its elements. A count that
/// the bytes left could not hold is refused before anything is allocated.
impl<T: Cdr> Cdr for Vec<T> {
    fn write(&self, w: &mut Writer) {
        let n = u32::try_from(self.len()).expect("a sequence of fewer than 2³² elements");
        n.write(w);
        for x in self {
            x.write(w);
        }
    }
    fn read(r: &mut Reader<'_>, field: &'static str) -> Result<Self, CdrError> {
        // Every element takes at least one byte.
        let n = r.length(field)?;
        (0..n).map(|_| T::read(r, field)).collect()
    }
}

/// A string: its length with the NUL (`u32`), its UTF-8 bytes, the NUL.
impl Cdr for String {
    fn write(&self, w: &mut Writer) {
        let n = u32::try_from(self.len() + 1).expect("a string shorter than 4 GiB");
        n.write(w);
        w.bytes.extend_from_slice(self.as_bytes());
        w.bytes.push(0);
    }
    fn read(r: &mut Reader<'_>, field: &'static str) -> Result<Self, CdrError> {
        let n = r.length(field)?;
        let raw = &r.bytes[r.at..r.at + n];
        r.at += n;
        match raw.split_last() {
            Some((0, text)) if !text.contains(&0) => std::str::from_utf8(text)
                .map(str::to_string)
                .map_err(|_| CdrError::Text { ty: r.ty, field }),
            _ => Err(CdrError::Text { ty: r.ty, field }),
        }
    }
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

    /// A sequence's or string's length (`u32`) of field `field`, refused
    /// when the bytes left could not hold that many elements of one byte.
    fn length(&mut self, field: &'static str) -> Result<usize, CdrError> {
        let n: u32 = self.read(field)?;
        let most = self.bytes.len() - self.at;
        if n as usize > most {
            return Err(CdrError::Length {
                ty: self.ty,
                field,
                claimed: n,
                most,
            });
        }
        Ok(n as usize)
    }

    /// The next field, named `field` (for errors).
    pub fn read<T: Cdr>(&mut self, field: &'static str) -> Result<T, CdrError> {
        T::read(self, field)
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

    /// Appends the next field.
    pub fn write<T: Cdr>(&mut self, v: &T) {
        v.write(self);
    }

    /// The body (no trailing padding: the DDS layer adds its own).
    pub fn into_bytes(self) -> Vec<u8> {
        self.bytes
    }
}

/// A DDS endpoint's QoS in the terms PX4's and ROS 2's endpoints set it,
/// apart from any DDS implementation (`rollo-dds` turns it into RustDDS's).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    /// Reliable (true) or best-effort.
    pub reliable: bool,
    /// Transient-local (true) or volatile.
    pub transient_local: bool,
    /// Keep-last depth.
    pub depth: u32,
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
        w.write(&1u8);
        w.write(&2u64);
        w.write(&3u16);
        w.write(&4.0f32);
        let b = w.into_bytes();
        assert_eq!(b.len(), 8 + 8 + 2 + 2 + 4);
        let mut r = Reader::new("t", &b);
        assert_eq!(r.read::<u8>("a").unwrap(), 1);
        assert_eq!(r.read::<u64>("b").unwrap(), 2);
        assert_eq!(r.read::<u16>("c").unwrap(), 3);
        assert_eq!(r.read::<f32>("d").unwrap(), 4.0);
        r.finish().unwrap();
    }

    #[test]
    fn strings_and_sequences_carry_their_length_and_align_after_it() {
        let mut w = Writer::new();
        w.write(&"odom".to_string());
        w.write(&vec![1.5f64, -2.0]);
        w.write(&String::new());
        let b = w.into_bytes();
        // "odom": length 5 (with the NUL), 5 bytes; the f64 sequence's
        // count at 12, its elements from 16 (8-aligned); the empty
        // string's length 1 and its NUL.
        assert_eq!(&b[..9], &[5, 0, 0, 0, b'o', b'd', b'o', b'm', 0]);
        assert_eq!(&b[12..16], &[2, 0, 0, 0]);
        assert_eq!(f64::from_le_bytes(b[16..24].try_into().unwrap()), 1.5);
        assert_eq!(&b[32..], &[1, 0, 0, 0, 0]);
        let mut r = Reader::new("t", &b);
        assert_eq!(r.read::<String>("a").unwrap(), "odom");
        assert_eq!(r.read::<Vec<f64>>("b").unwrap(), [1.5, -2.0]);
        assert_eq!(r.read::<String>("c").unwrap(), "");
        r.finish().unwrap();
    }

    #[test]
    fn a_length_past_the_end_or_a_string_without_its_nul_is_refused() {
        // A sequence claiming 2³²−1 elements in 8 bytes: refused, not allocated.
        let mut r = Reader::new("t", &[0xff, 0xff, 0xff, 0xff, 0, 0, 0, 0]);
        assert!(matches!(
            r.read::<Vec<f64>>("s"),
            Err(CdrError::Length {
                claimed: u32::MAX,
                most: 4,
                ..
            })
        ));
        let mut r = Reader::new("t", &[2, 0, 0, 0, b'a', b'b']);
        assert!(matches!(r.read::<String>("f"), Err(CdrError::Text { .. })));
        let mut r = Reader::new("t", &[3, 0, 0, 0, 0xff, 0xfe, 0]);
        assert!(matches!(r.read::<String>("f"), Err(CdrError::Text { .. })));
        let mut r = Reader::new("t", &[0, 0, 0, 0]);
        assert!(matches!(r.read::<String>("f"), Err(CdrError::Text { .. })));
    }

    #[test]
    fn short_long_and_bad_bool_bodies_are_refused() {
        let mut r = Reader::new("t", &[0; 4]);
        assert!(matches!(
            r.read::<u64>("a"),
            Err(CdrError::Short { need: 8, .. })
        ));
        let mut r = Reader::new("t", &[0; 12]);
        r.read::<u32>("a").unwrap();
        assert!(matches!(r.finish(), Err(CdrError::Long { .. })));
        let mut r = Reader::new("t", &[2]);
        assert!(matches!(
            r.read::<bool>("f"),
            Err(CdrError::Bool { value: 2, .. })
        ));
        // Up to 3 bytes of DDS padding to a multiple of 4 are accepted.
        let mut r = Reader::new("t", &[1, 0, 0, 0]);
        r.read::<u8>("a").unwrap();
        r.finish().unwrap();
    }
}
