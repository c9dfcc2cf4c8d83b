//! Schemas of the messages, generated from their definitions: every message
//! is declared through [`message!`](crate::message), which emits the struct
//! and its field list, from which [`idl`] writes the OMG IDL schema that
//! Foxglove and the `mcap` tools read. The wire form of a recorded message
//! is CDR (little endian): a 4-byte encapsulation header and then the
//! struct's own bytes, which is CDR exactly because every message is
//! `#[repr(C)]`, naturally aligned and without padding — [`layout_is_cdr`]
//! checks that, message by message, in the tests. Every `f64` therefore
//! round-trips bit for bit, NaN payloads included.

/// One field of a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Field {
    /// The field's name.
    pub name: &'static str,
    /// The IDL type of the field (its element type for an array).
    pub ty: &'static str,
    /// Array length, 0 for a scalar.
    pub len: usize,
    /// Byte offset in the struct.
    pub offset: usize,
    /// Size in bytes.
    pub size: usize,
    /// Alignment of the element (bytes).
    pub align: usize,
    /// Its doc comment (unit and frame), lines joined by `\n`.
    pub doc: &'static str,
}

/// A message with a generated schema.
///
/// # Safety
///
/// Implement only through [`message!`](crate::message): [`to_cdr`] and
/// [`from_cdr`] read and write the struct as bytes, which is sound because
/// the macro admits only fields of [`IdlType`]s (numbers, arrays of
/// numbers, [`crate::Header`]), every bit pattern of which is a value, and
/// [`layout_is_cdr`] (checked before every use) rules out padding.
#[allow(unsafe_code)]
pub unsafe trait Message: Copy + Default + 'static {
    /// The iceoryx2 type name (versioned), e.g. `rollo.ImuSample.v1`.
    const TYPE_NAME: &'static str;
    /// The struct's name, e.g. `ImuSample`.
    const NAME: &'static str;
    /// Its doc comment, lines joined by `\n`.
    const DOC: &'static str;
    /// Whether the struct's bytes are its CDR encoding (see
    /// [`cdr_layout`]); `message!` refuses to compile a message where not.
    const CDR_LAYOUT: bool;
    /// The fields, in order.
    fn fields() -> Vec<Field>;
}

/// A type a message field can have, with its IDL spelling.
pub trait IdlType {
    /// The IDL element type.
    const IDL: &'static str;
    /// Array length (0: scalar).
    const LEN: usize = 0;
    /// Alignment of the element (bytes).
    const ALIGN: usize;
}

macro_rules! primitive {
    ($($t:ty => $idl:literal),*) => {
        $(impl IdlType for $t {
            const IDL: &'static str = $idl;
            const ALIGN: usize = std::mem::size_of::<$t>();
        })*
    };
}
primitive!(f64 => "double", u64 => "uint64", u32 => "uint32", u8 => "uint8");

impl<T: IdlType, const N: usize> IdlType for [T; N] {
    const IDL: &'static str = T::IDL;
    const LEN: usize = N;
    const ALIGN: usize = T::ALIGN;
}

impl IdlType for crate::Header {
    const IDL: &'static str = "Header";
    const ALIGN: usize = 8;
}

fn struct_idl(name: &str, fields: &[Field]) -> String {
    let mut s = format!("  struct {name} {{\n");
    for f in fields {
        if f.len > 0 {
            s.push_str(&format!("    {} {}[{}];\n", f.ty, f.name, f.len));
        } else {
            s.push_str(&format!("    {} {};\n", f.ty, f.name));
        }
    }
    s.push_str("  };\n");
    s
}

/// The OMG IDL schema of `T` (module `rollo`, with `Header` when used);
/// its schema name is [`schema_name`].
pub fn idl<T: Message>() -> String {
    let fields = T::fields();
    let mut s = String::from("module rollo {\n");
    if T::NAME != "Header" && fields.iter().any(|f| f.ty == "Header") {
        s.push_str(&struct_idl("Header", &crate::Header::fields()));
    }
    s.push_str(&struct_idl(T::NAME, &fields));
    s.push_str("};\n");
    s
}

/// The schema name of `T` in a recording, e.g. `rollo::ImuSample`.
pub fn schema_name<T: Message>() -> String {
    format!("rollo::{}", T::NAME)
}

/// Whether `T`'s bytes are its CDR encoding: every field starts where the
/// previous one ends and is aligned there (to its element size, at most 8),
/// so there is no padding anywhere and CDR places each field where the
/// struct has it.
pub fn layout_is_cdr<T: Message>() -> bool {
    T::CDR_LAYOUT
}

/// The check behind [`Message::CDR_LAYOUT`], at compile time: `fields` are
/// (offset, size, element alignment) in declaration order, `total` the
/// struct's size.
pub const fn cdr_layout(fields: &[(usize, usize, usize)], total: usize) -> bool {
    let mut at: usize = 0;
    let mut k = 0;
    while k < fields.len() {
        let (offset, size, align) = fields[k];
        // Already aligned where the field starts: no padding before it,
        // so CDR (which would pad to the alignment) puts it there too.
        let a = if align > 8 { 8 } else { align };
        if !at.is_multiple_of(a) || at != offset {
            return false;
        }
        at += size;
        k += 1;
    }
    at == total
}

/// The CDR encapsulation header: plain CDR, little endian.
pub const CDR_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// The CDR encoding of `m` (4-byte header, then the struct's bytes); `None`
/// if `T` is not laid out as CDR.
pub fn to_cdr<T: Message>(m: &T) -> Option<Vec<u8>> {
    if !layout_is_cdr::<T>() || cfg!(target_endian = "big") {
        return None;
    }
    let n = std::mem::size_of::<T>();
    let mut out = Vec::with_capacity(4 + n);
    out.extend_from_slice(&CDR_LE);
    // SAFETY: T is plain data without padding (the trait's contract and
    // the layout check above), so its n bytes are initialized.
    #[allow(unsafe_code)]
    let bytes = unsafe { std::slice::from_raw_parts((m as *const T).cast::<u8>(), n) };
    out.extend_from_slice(bytes);
    Some(out)
}

/// The message of a CDR encoding made by [`to_cdr`]; `None` if the length
/// or header does not match `T`.
pub fn from_cdr<T: Message>(data: &[u8]) -> Option<T> {
    let n = std::mem::size_of::<T>();
    if data.len() != 4 + n || data[..4] != CDR_LE || !layout_is_cdr::<T>() {
        return None;
    }
    // SAFETY: the length is checked; every bit pattern of T's fields is a
    // value (the trait's contract); read_unaligned copes with any alignment.
    #[allow(unsafe_code)]
    let m = unsafe { std::ptr::read_unaligned(data[4..].as_ptr().cast::<T>()) };
    Some(m)
}

/// The common header at the front of an encoded message (every message but
/// [`crate::Header`] itself starts with one).
pub fn header_of(data: &[u8]) -> Option<crate::Header> {
    let u = |k: usize| {
        data.get(4 + 8 * k..12 + 8 * k)
            .map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")))
    };
    Some(crate::Header::new(u(0)?, u(1)?, u(2)?))
}

/// The common header of message `m` (every message but [`crate::Header`]
/// itself starts with one), read from its encoding.
pub fn message_header<T: Message>(m: &T) -> Option<crate::Header> {
    header_of(&to_cdr(m)?)
}

/// Declares a message: the struct (`#[repr(C)]`, plain data, the usual
/// derives, its iceoryx2 type name) and its [`Message`] field list.
#[macro_export]
macro_rules! message {
    (
        $(#[doc = $doc:literal])*
        #[type_name($tn:literal)]
        pub struct $name:ident {
            $( $(#[doc = $fdoc:literal])* pub $f:ident : $t:ty ),* $(,)?
        }
    ) => {
        $(#[doc = $doc])*
        #[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
        #[type_name($tn)]
        #[repr(C)]
        pub struct $name {
            $( $(#[doc = $fdoc])* pub $f: $t ),*
        }

        // SAFETY: the fields are IdlTypes (the macro's input), see Message.
        #[allow(unsafe_code)]
        unsafe impl $crate::schema::Message for $name {
            const TYPE_NAME: &'static str = $tn;
            const NAME: &'static str = stringify!($name);
            const DOC: &'static str = concat!($($doc, "\n"),*);
            const CDR_LAYOUT: bool = $crate::schema::cdr_layout(
                &[$((
                    ::std::mem::offset_of!($name, $f),
                    ::std::mem::size_of::<$t>(),
                    <$t as $crate::schema::IdlType>::ALIGN,
                )),*],
                ::std::mem::size_of::<$name>(),
            );
            fn fields() -> Vec<$crate::schema::Field> {
                vec![$($crate::schema::Field {
                    name: stringify!($f),
                    ty: <$t as $crate::schema::IdlType>::IDL,
                    len: <$t as $crate::schema::IdlType>::LEN,
                    offset: ::std::mem::offset_of!($name, $f),
                    size: ::std::mem::size_of::<$t>(),
                    align: <$t as $crate::schema::IdlType>::ALIGN,
                    doc: concat!($($fdoc, "\n"),*),
                }),*]
            }
        }

        const _: () = assert!(
            <$name as $crate::schema::Message>::CDR_LAYOUT,
            concat!(stringify!($name), " is not laid out as CDR (padding or misalignment)")
        );
    };
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::*;

    /// The reserved words of OMG IDL 4.2 (§7.2.4, Table 7-6). IDL
    /// identifiers collide with them case-insensitively, so a field named
    /// `sequence` (or `Sequence`) is a syntax error to Foxglove's parser.
    const IDL_KEYWORDS: &[&str] = &[
        "abstract",
        "any",
        "alias",
        "attribute",
        "bitfield",
        "bitmask",
        "bitset",
        "boolean",
        "case",
        "char",
        "component",
        "connector",
        "const",
        "consumes",
        "context",
        "custom",
        "default",
        "double",
        "exception",
        "emits",
        "enum",
        "eventtype",
        "factory",
        "false",
        "finder",
        "fixed",
        "float",
        "getraises",
        "getter",
        "home",
        "import",
        "in",
        "inout",
        "interface",
        "local",
        "long",
        "manages",
        "map",
        "mirrorport",
        "module",
        "multiple",
        "native",
        "object",
        "octet",
        "oneway",
        "out",
        "primarykey",
        "private",
        "port",
        "porttype",
        "provides",
        "public",
        "publishes",
        "raises",
        "readonly",
        "setraises",
        "setter",
        "sequence",
        "short",
        "string",
        "struct",
        "supports",
        "switch",
        "true",
        "truncatable",
        "typedef",
        "typeid",
        "typename",
        "typeprefix",
        "unsigned",
        "union",
        "uses",
        "valuebase",
        "valuetype",
        "void",
        "wchar",
        "wstring",
        "int8",
        "uint8",
        "int16",
        "int32",
        "int64",
        "uint16",
        "uint32",
        "uint64",
    ];

    /// Every message's bytes are its CDR encoding, its IDL names every
    /// field, and no name (field or struct) is an IDL keyword in any case.
    #[test]
    fn every_message_is_cdr_and_has_a_schema() {
        fn check<T: Message>() {
            assert!(layout_is_cdr::<T>(), "{} is not laid out as CDR", T::NAME);
            let idl = idl::<T>();
            let reserved = |n: &str| IDL_KEYWORDS.contains(&n.to_ascii_lowercase().as_str());
            assert!(!reserved(T::NAME), "{} is an IDL keyword", T::NAME);
            for f in T::fields() {
                assert!(idl.contains(&format!(" {}", f.name)), "{}: {idl}", T::NAME);
                assert!(
                    !reserved(f.name),
                    "{}.{} is an OMG IDL keyword: Foxglove cannot parse the schema",
                    T::NAME,
                    f.name
                );
                assert!(
                    !f.name.starts_with('_')
                        && f.name
                            .chars()
                            .all(|c| c.is_ascii_alphanumeric() || c == '_'),
                    "{}.{} is not an IDL identifier",
                    T::NAME,
                    f.name
                );
            }
        }
        check::<Header>();
        check::<ImuSample>();
        check::<PositionFix>();
        check::<TrueState>();
        check::<StateEstimate>();
        check::<TerrainQuery>();
        check::<TerrainAnswer>();
        check::<ControlReference>();
        check::<WrenchRequest>();
        check::<RotorCommand>();
        check::<Diagnostics>();
        assert!(idl::<ImuSample>().contains("struct Header"));
        assert!(idl::<ImuSample>().contains("double gyro[3];"));
    }

    /// Every f64 round-trips bit for bit, NaN payloads included.
    #[test]
    fn cdr_round_trips_exactly() {
        let mut e = StateEstimate {
            header: Header::new(7, 8, 9),
            ..StateEstimate::default()
        };
        e.omega = [f64::from_bits(0x7ff8_dead_beef_0001), -0.0, 1e-310];
        e.covariance[24] = std::f64::consts::PI;
        let bytes = to_cdr(&e).unwrap();
        assert_eq!(bytes.len(), 4 + std::mem::size_of::<StateEstimate>());
        let back: StateEstimate = from_cdr(&bytes).unwrap();
        assert_eq!(back.omega.map(f64::to_bits), e.omega.map(f64::to_bits));
        assert_eq!(back.covariance, e.covariance);
        assert_eq!(header_of(&bytes), Some(Header::new(7, 8, 9)));
        assert!(from_cdr::<ImuSample>(&bytes).is_none());
    }
}
