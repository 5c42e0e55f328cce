//! The LCM wire format's primitives (big-endian, 8-byte fingerprint
//! prefix, booleans as one byte, strings as int32 length incl. NUL), used
//! by the code build.rs generates from the `.lcm` files.

use std::fmt;

#[derive(Clone, Debug, PartialEq, Eq)]
/// Why a buffer is not a message of the type decoded.
pub enum DecodeError {
    /// The first 8 bytes are not this type's fingerprint.
    Fingerprint {
        /// This type's fingerprint.
        expected: u64,
        /// The message's first 8 bytes.
        found: u64,
    },
    /// The buffer ends before the field does.
    Truncated {
        /// The field being read.
        field: &'static str,
        /// Bytes it needs.
        needed: usize,
        /// Bytes left.
        available: usize,
    },
    /// An array length field is negative.
    NegativeLength {
        /// The array.
        field: &'static str,
        /// The length read.
        value: i64,
    },
    /// Bytes left after a complete message.
    TrailingBytes {
        /// How many.
        extra: usize,
    },
    /// A string that is not UTF-8 or lacks its length.
    BadString {
        /// The string field.
        field: &'static str,
    },
}

impl fmt::Display for DecodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DecodeError::Fingerprint { expected, found } => {
                write!(f, "fingerprint 0x{:016x} is not the expected 0x{:016x}", found, expected)
            }
            DecodeError::Truncated { field, needed, available } => {
                write!(f, "truncated at `{}`: needs {} more bytes, {} left", field, needed, available)
            }
            DecodeError::NegativeLength { field, value } => write!(f, "array `{}` has negative length {}", field, value),
            DecodeError::TrailingBytes { extra } => write!(f, "{} bytes after the end of the message", extra),
            DecodeError::BadString { field } => write!(f, "string `{}` is malformed", field),
        }
    }
}

impl std::error::Error for DecodeError {}

#[derive(Clone, Debug, PartialEq, Eq)]
/// Why a value cannot be encoded.
pub enum EncodeError {
    /// A vector's length differs from its declared dimension.
    LengthMismatch {
        /// The array.
        field: &'static str,
        /// The dimension its length field (or the .lcm constant) says.
        declared: i64,
        /// The vector's length.
        actual: usize,
    },
}

impl fmt::Display for EncodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EncodeError::LengthMismatch { field, declared, actual } => {
                write!(f, "array `{}` has {} elements but its dimension says {}", field, actual, declared)
            }
        }
    }
}

impl std::error::Error for EncodeError {}

/// A vector's length against its declared dimension (a negative dimension never matches).
pub fn check_len(field: &'static str, actual: usize, declared: i64) -> Result<(), EncodeError> {
    if declared < 0 || actual as i64 != declared {
        return Err(EncodeError::LengthMismatch { field, declared, actual });
    }
    Ok(())
}

/// A dimension read from the message, as a usize.
pub fn dim(field: &'static str, declared: i64) -> Result<usize, DecodeError> {
    if declared < 0 {
        return Err(DecodeError::NegativeLength { field, value: declared });
    }
    Ok(declared as usize)
}

macro_rules! put {
    ($name:ident, $t:ty) => {
        #[doc = concat!("Appends a big-endian `", stringify!($t), "`.")]
        #[inline]
        pub fn $name(out: &mut Vec<u8>, v: $t) {
            out.extend_from_slice(&v.to_be_bytes());
        }
    };
}
put!(put_i8, i8);
put!(put_u8, u8);
put!(put_i16, i16);
put!(put_i32, i32);
put!(put_i64, i64);
put!(put_u64, u64);
put!(put_f32, f32);
put!(put_f64, f64);

#[inline]
/// Appends a boolean (one byte, 0 or 1).
pub fn put_bool(out: &mut Vec<u8>, v: bool) {
    out.push(v as u8);
}

/// Appends a string: int32 length including the NUL, the bytes, the NUL.
pub fn put_string(out: &mut Vec<u8>, s: &str) {
    put_i32(out, (s.len() + 1) as i32);
    out.extend_from_slice(s.as_bytes());
    out.push(0);
}

/// Cursor over one received message.
pub struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
}

macro_rules! get {
    ($name:ident, $t:ty, $n:expr) => {
        #[doc = concat!("Reads a big-endian `", stringify!($t), "` for `field`.")]
        #[inline]
        pub fn $name(&mut self, field: &'static str) -> Result<$t, DecodeError> {
            let b = self.take(field, $n)?;
            Ok(<$t>::from_be_bytes(b.try_into().unwrap()))
        }
    };
}

impl<'a> Reader<'a> {
    /// A cursor at the start of `buf`.
    pub fn new(buf: &'a [u8]) -> Reader<'a> {
        Reader { buf, pos: 0 }
    }

    /// Bytes not read yet.
    pub fn remaining(&self) -> usize {
        self.buf.len() - self.pos
    }

    #[inline]
    /// Refuses to go on unless `n` more bytes are left (before reserving for `field`).
    pub fn need(&self, field: &'static str, n: usize) -> Result<(), DecodeError> {
        if n > self.remaining() {
            return Err(DecodeError::Truncated { field, needed: n, available: self.remaining() });
        }
        Ok(())
    }

    /// A count of array rows whose size is only known row by row: more rows
    /// than bytes left means empty rows; at most 2^20 of those are accepted.
    pub fn rows(&self, field: &'static str, n: usize) -> Result<(), DecodeError> {
        if n > self.remaining().max(1 << 20) {
            return Err(DecodeError::Truncated { field, needed: n, available: self.remaining() });
        }
        Ok(())
    }

    #[inline]
    fn take(&mut self, field: &'static str, n: usize) -> Result<&'a [u8], DecodeError> {
        self.need(field, n)?;
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    /// Reads the 8-byte fingerprint and checks it is `expected`.
    pub fn fingerprint(&mut self, expected: u64) -> Result<(), DecodeError> {
        let found = self.get_u64("fingerprint")?;
        if found != expected {
            return Err(DecodeError::Fingerprint { expected, found });
        }
        Ok(())
    }

    get!(get_i8, i8, 1);
    get!(get_u8, u8, 1);
    get!(get_i16, i16, 2);
    get!(get_i32, i32, 4);
    get!(get_i64, i64, 8);
    get!(get_u64, u64, 8);
    get!(get_f32, f32, 4);
    get!(get_f64, f64, 8);

    #[inline]
    /// Reads a boolean (any nonzero byte is true).
    pub fn get_bool(&mut self, field: &'static str) -> Result<bool, DecodeError> {
        Ok(self.get_i8(field)? != 0)
    }

    /// Reads a string into `s`, reusing its capacity.
    pub fn get_string_into(&mut self, field: &'static str, s: &mut String) -> Result<(), DecodeError> {
        let len = self.get_i32(field)?;
        if len < 1 {
            return Err(DecodeError::BadString { field });
        }
        let b = self.take(field, len as usize)?;
        let text = std::str::from_utf8(&b[..b.len() - 1]).map_err(|_| DecodeError::BadString { field })?;
        s.clear();
        s.push_str(text);
        Ok(())
    }

    /// Ends the message: no bytes may be left.
    pub fn finish(self) -> Result<(), DecodeError> {
        match self.remaining() {
            0 => Ok(()),
            extra => Err(DecodeError::TrailingBytes { extra }),
        }
    }
}
