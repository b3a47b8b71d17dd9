//! What reading a field of binary data can fail on, for both readers of it: MCAP records
//! (`mcapio::records::Cur`) and ROS 2 CDR messages (`capture::cdr::Cdr`). One error type that
//! names the field, so that a caller can match on the cause and the texts are written once.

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

/// The layers above report a field's failure inside their own messages.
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
}
