//! Reading fields of binary data, for both readers of it: MCAP records
//! (`mcapio::records::Cur`) and ROS 2 CDR messages (`capture::cdr::Cdr`). One bounds-checked
//! cursor ([`Cursor`]) and one error type that names the field, so that a caller can match on
//! the cause and the texts are written once.

/// A field of a record or message that cannot be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FieldError {
    /// The field runs past the end of the record or message that holds it.
    #[error("field `{field}` needs {need} bytes{} but the {container} has {left} left", at_offset(*.offset))]
    Short {
        field: String,
        need: usize,
        /// Where the field starts in the message, when the reader knows it.
        offset: Option<usize>,
        /// "record" or "message".
        container: &'static str,
        left: usize,
    },
    #[error("field `{field}` is not valid UTF-8")]
    NotUtf8 { field: String },
    /// A 64-bit length that does not fit this machine's address space.
    #[error("field `{field}` is too long")]
    TooLong { field: String },
    /// A sequence declares more elements than the bytes left can hold.
    #[error("field `{field}` declares {count} elements but only {left} bytes are left")]
    TooManyElements {
        field: String,
        count: usize,
        left: usize,
    },
    /// A map holds a key twice.
    #[error("field `{field}` repeats the key {key:?}")]
    RepeatedKey { field: String, key: String },
    /// A field whose length must be a multiple of its entries' size.
    #[error("field `{field}` is {len} bytes, not a multiple of {entry}")]
    Ragged {
        field: String,
        len: usize,
        entry: usize,
    },
    #[error("{len} bytes is too short for a CDR message (4-byte encapsulation header)")]
    NoEncapsulation { len: usize },
    #[error("unsupported CDR encapsulation {0:#04x} {1:#04x} (expected plain CDR or XCDR2)")]
    Encapsulation(u8, u8),
}

fn at_offset(offset: Option<usize>) -> String {
    offset
        .map(|o| format!(" at offset {o}"))
        .unwrap_or_default()
}

/// A bounds-checked cursor over bytes, the part that the MCAP record reader
/// (`mcapio::records::Cur`) and the CDR reader (`capture::cdr::Cdr`) share: every read names
/// the field it was reading when it fails.
#[derive(Debug, Clone)]
pub struct Cursor<'a> {
    buf: &'a [u8],
    pos: usize,
    /// Where `buf` starts in what holds it, when errors give the field's offset there.
    origin: Option<usize>,
    /// What holds the bytes, for errors: "record" or "message".
    container: &'static str,
}

impl<'a> Cursor<'a> {
    /// A cursor over `buf`, held by a `container` ("record" or "message") in which `buf`
    /// starts at `origin` (when errors should say where a field starts).
    pub fn new(buf: &'a [u8], container: &'static str, origin: Option<usize>) -> Self {
        Self {
            buf,
            pos: 0,
            origin,
            container,
        }
    }

    /// Bytes left (none once the position has been aligned past the end).
    pub fn remaining(&self) -> usize {
        self.buf.len().saturating_sub(self.pos)
    }

    pub fn position(&self) -> usize {
        self.pos
    }

    /// Moves the position forward to a multiple of `n` (CDR's alignment); it may pass the
    /// end, and the next read then fails.
    pub fn align(&mut self, n: usize) {
        let rem = self.pos % n;
        if rem != 0 {
            self.pos += n - rem;
        }
    }

    /// The next `n` bytes.
    pub fn take(&mut self, n: usize, field: &str) -> Result<&'a [u8], FieldError> {
        match self.pos.checked_add(n) {
            Some(end) if end <= self.buf.len() => {
                let out = &self.buf[self.pos..end];
                self.pos = end;
                Ok(out)
            }
            _ => Err(FieldError::Short {
                field: field.to_owned(),
                need: n,
                offset: self.origin.map(|o| o + self.pos),
                container: self.container,
                left: self.remaining(),
            }),
        }
    }

    /// The next `N` bytes as an array.
    pub fn array<const N: usize>(&mut self, field: &str) -> Result<[u8; N], FieldError> {
        let mut out = [0u8; N];
        out.copy_from_slice(self.take(N, field)?);
        Ok(out)
    }

    /// Everything left.
    pub fn rest(&mut self) -> &'a [u8] {
        let out = self.buf.get(self.pos..).unwrap_or(&[]);
        self.pos = self.pos.max(self.buf.len());
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_texts_name_the_field_and_where_it_runs_out() {
        let e = FieldError::Short {
            field: "height".into(),
            need: 4,
            offset: Some(12),
            container: "message",
            left: 2,
        };
        assert_eq!(
            e.to_string(),
            "field `height` needs 4 bytes at offset 12 but the message has 2 left"
        );
        let e = FieldError::Short {
            field: "schema.name".into(),
            need: 9,
            offset: None,
            container: "record",
            left: 3,
        };
        assert_eq!(
            e.to_string(),
            "field `schema.name` needs 9 bytes but the record has 3 left"
        );
        assert_eq!(
            FieldError::Encapsulation(1, 2).to_string(),
            "unsupported CDR encapsulation 0x01 0x02 (expected plain CDR or XCDR2)"
        );
    }

    #[test]
    fn the_cursor_says_where_a_field_runs_out_in_what_holds_it() {
        let mut c = Cursor::new(&[1, 2, 3, 4, 5], "message", Some(4));
        assert_eq!(c.array::<2>("a").unwrap(), [1, 2]);
        c.align(4);
        assert_eq!(c.position(), 4);
        assert_eq!(
            c.take(2, "b").unwrap_err(),
            FieldError::Short {
                field: "b".into(),
                need: 2,
                offset: Some(8),
                container: "message",
                left: 1,
            }
        );
        c.align(8);
        assert_eq!(c.remaining(), 0);
        assert!(c.rest().is_empty());
        let mut r = Cursor::new(&[9, 8, 7], "record", None);
        r.take(1, "x").unwrap();
        assert_eq!(r.rest(), &[8, 7]);
        let e = r.take(1, "y").unwrap_err();
        assert_eq!(
            e.to_string(),
            "field `y` needs 1 bytes but the record has 0 left"
        );
    }
}
