//! A small reader for ROS 2's serialization, OMG CDR (XCDR1 and plain XCDR2), covering the
//! field types of the messages physquant reads. Every read is bounds-checked; sequence
//! lengths are checked against the bytes left before anything is allocated.

pub type CdrResult<T> = Result<T, FieldError>;

use crate::wire::{Cursor, FieldError};

/// The message's body after its 4-byte encapsulation header; offsets in errors count from the
/// message's start.
pub struct Cdr<'a> {
    body: Cursor<'a>,
    little_endian: bool,
    /// XCDR2 aligns 8-byte values to 4.
    max_align: usize,
}

impl<'a> Cdr<'a> {
    /// Checks the 4-byte encapsulation header and positions at the body.
    pub fn new(data: &'a [u8]) -> CdrResult<Self> {
        if data.len() < 4 {
            return Err(FieldError::NoEncapsulation { len: data.len() });
        }
        let (little_endian, max_align) = match (data[0], data[1]) {
            (0x00, 0x00) => (false, 8),
            (0x00, 0x01) => (true, 8),
            (0x00, 0x06) => (false, 4),
            (0x00, 0x07) => (true, 4),
            (a, b) => return Err(FieldError::Encapsulation(a, b)),
        };
        Ok(Self {
            body: Cursor::new(&data[4..], "message", Some(4)),
            little_endian,
            max_align,
        })
    }

    fn align(&mut self, n: usize) {
        self.body.align(n.min(self.max_align));
    }

    fn take(&mut self, n: usize, field: &str) -> CdrResult<&'a [u8]> {
        self.body.take(n, field)
    }

    fn fixed<const N: usize>(&mut self, field: &str) -> CdrResult<[u8; N]> {
        self.align(N);
        let mut out: [u8; N] = self.body.array(field)?;
        if !self.little_endian {
            out.reverse();
        }
        Ok(out)
    }

    pub fn u8(&mut self, field: &str) -> CdrResult<u8> {
        Ok(self.take(1, field)?[0])
    }

    pub fn u32(&mut self, field: &str) -> CdrResult<u32> {
        Ok(u32::from_le_bytes(self.fixed(field)?))
    }

    pub fn i32(&mut self, field: &str) -> CdrResult<i32> {
        Ok(i32::from_le_bytes(self.fixed(field)?))
    }

    pub fn f64(&mut self, field: &str) -> CdrResult<f64> {
        Ok(f64::from_le_bytes(self.fixed(field)?))
    }

    pub fn string(&mut self, field: &str) -> CdrResult<String> {
        let len = self.u32(field)? as usize;
        let raw = self.take(len, field)?;
        let raw = raw.strip_suffix(&[0]).unwrap_or(raw);
        String::from_utf8(raw.to_vec()).map_err(|_| FieldError::NotUtf8 {
            field: field.to_owned(),
        })
    }

    /// `uint8[]`: borrowed, no copy.
    pub fn bytes(&mut self, field: &str) -> CdrResult<&'a [u8]> {
        let len = self.u32(field)? as usize;
        self.take(len, field)
    }

    /// Offset of the next byte within the whole message (for zero-copy slicing by the caller).
    pub fn message_offset(&self) -> usize {
        self.body.position() + 4
    }

    pub fn f64_seq(&mut self, field: &str) -> CdrResult<Vec<f64>> {
        let len = self.u32(field)? as usize;
        self.check_count(len, 8, field)?;
        (0..len).map(|_| self.f64(field)).collect()
    }

    pub fn f64_array<const N: usize>(&mut self, field: &str) -> CdrResult<[f64; N]> {
        let mut out = [0f64; N];
        for v in &mut out {
            *v = self.f64(field)?;
        }
        Ok(out)
    }

    pub fn string_seq(&mut self, field: &str) -> CdrResult<Vec<String>> {
        let len = self.u32(field)? as usize;
        self.check_count(len, 4, field)?;
        (0..len).map(|_| self.string(field)).collect()
    }

    /// A sequence length of `count` elements of at least `min_size` bytes must fit.
    pub fn check_count(&self, count: usize, min_size: usize, field: &str) -> CdrResult<()> {
        let left = self.body.remaining();
        if count.saturating_mul(min_size) > left {
            return Err(FieldError::TooManyElements {
                field: field.to_owned(),
                count,
                left,
            });
        }
        Ok(())
    }
}

/// A writer of little-endian plain CDR (what ROS 2's default middleware sends), for the
/// messages physquant writes. Alignment is relative to the body after the encapsulation
/// header, as readers expect.
#[derive(Debug, Default)]
pub struct CdrWriter {
    body: Vec<u8>,
}

impl CdrWriter {
    pub fn new() -> Self {
        Self::default()
    }

    fn align(&mut self, n: usize) {
        while !self.body.len().is_multiple_of(n) {
            self.body.push(0);
        }
    }

    pub fn u8(&mut self, v: u8) -> &mut Self {
        self.body.push(v);
        self
    }

    /// A `uint8[]`: its length, then the bytes.
    pub fn bytes(&mut self, v: &[u8]) -> &mut Self {
        self.u32(v.len() as u32);
        self.body.extend_from_slice(v);
        self
    }

    pub fn u32(&mut self, v: u32) -> &mut Self {
        self.align(4);
        self.body.extend_from_slice(&v.to_le_bytes());
        self
    }

    pub fn i32(&mut self, v: i32) -> &mut Self {
        self.align(4);
        self.body.extend_from_slice(&v.to_le_bytes());
        self
    }

    pub fn f64(&mut self, v: f64) -> &mut Self {
        self.align(8);
        self.body.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// A string: its length with the terminating NUL, the bytes, the NUL.
    pub fn string(&mut self, s: &str) -> &mut Self {
        self.u32(s.len() as u32 + 1);
        self.body.extend_from_slice(s.as_bytes());
        self.body.push(0);
        self
    }

    pub fn string_seq(&mut self, v: &[String]) -> &mut Self {
        self.u32(v.len() as u32);
        for s in v {
            self.string(s);
        }
        self
    }

    pub fn f64_seq(&mut self, v: &[f64]) -> &mut Self {
        self.u32(v.len() as u32);
        for x in v {
            self.f64(*x);
        }
        self
    }

    /// The message: the encapsulation header (CDR, little endian) and the body.
    pub fn finish(&self) -> Vec<u8> {
        let mut out = vec![0x00, 0x01, 0x00, 0x00];
        out.extend_from_slice(&self.body);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn aligns_relative_to_the_body() {
        // header LE, u8 then u32 aligned to 4 within the body.
        let data = [0, 1, 0, 0, 7, 0xAA, 0xAA, 0xAA, 5, 0, 0, 0];
        let mut c = Cdr::new(&data).unwrap();
        assert_eq!(c.u8("a").unwrap(), 7);
        assert_eq!(c.u32("b").unwrap(), 5);
    }

    #[test]
    fn big_endian() {
        let data = [0, 0, 0, 0, 0, 0, 1, 2];
        assert_eq!(Cdr::new(&data).unwrap().u32("x").unwrap(), 0x0102);
    }

    #[test]
    fn oversized_sequences_fail_before_allocating() {
        let data = [0, 1, 0, 0, 0xFF, 0xFF, 0xFF, 0x7F];
        let err = Cdr::new(&data).unwrap().f64_seq("d").unwrap_err();
        assert!(
            matches!(
                err,
                FieldError::TooManyElements {
                    count: 0x7FFF_FFFF,
                    left: 0,
                    ..
                }
            ),
            "{err}"
        );
    }
}
