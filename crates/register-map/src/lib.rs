//! The register map as pure functions: SI values to register words and back, and the reads
//! a device needs each tick. No I/O.

use ferroclimb_scene::schema::hardware::{DriveMap, Field, Format, Localiser, Table, span};

/// A value that does not fit its register.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[error("{value} does not fit a {format:?} register at scale {scale}")]
pub struct RangeError {
    /// The SI value.
    pub value: f64,
    /// The register format.
    pub format: Format,
    /// Its scale.
    pub scale: f64,
}

/// Register words of one value (one or two are used).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Words {
    words: [u16; 2],
    len: usize,
}

impl Words {
    /// One raw register word, e.g. a control word's value.
    pub fn raw(word: u16) -> Self {
        Self {
            words: [word, 0],
            len: 1,
        }
    }

    /// The words, high first.
    pub fn as_slice(&self) -> &[u16] {
        &self.words[..self.len]
    }
}

/// `value` (SI) as the field's count, rounded to the nearest; an out-of-range or non-finite
/// value is an error, never a saturated or wrapped count.
pub fn encode(field: &Field, value: f64, invert: bool) -> Result<Words, RangeError> {
    let scale = field.scale.get();
    let err = RangeError {
        value,
        format: field.format,
        scale,
    };
    let count = (if invert { -value } else { value } / scale).round();
    let (lo, hi) = match field.format {
        Format::U16 => (0.0, f64::from(u16::MAX)),
        Format::I16 => (f64::from(i16::MIN), f64::from(i16::MAX)),
        Format::U32 => (0.0, f64::from(u32::MAX)),
        Format::I32 => (f64::from(i32::MIN), f64::from(i32::MAX)),
    };
    if !count.is_finite() || count < lo || count > hi {
        return Err(err);
    }
    // In range and whole, so the casts are exact.
    Ok(match field.format {
        Format::U16 => Words {
            words: [count as u16, 0],
            len: 1,
        },
        Format::I16 => Words {
            words: [count as i16 as u16, 0],
            len: 1,
        },
        Format::U32 => split(count as u32),
        Format::I32 => split(count as i32 as u32),
    })
}

fn split(v: u32) -> Words {
    Words {
        words: [(v >> 16) as u16, v as u16],
        len: 2,
    }
}

/// The SI value of the field's words (`words` starts at the field's address).
pub fn decode(field: &Field, words: &[u16], invert: bool) -> f64 {
    let w = |i: usize| words.get(i).copied().unwrap_or(0);
    let joined = (u32::from(w(0)) << 16) | u32::from(w(1));
    let count = match field.format {
        Format::U16 => f64::from(w(0)),
        Format::I16 => f64::from(w(0) as i16),
        Format::U32 => f64::from(joined),
        Format::I32 => f64::from(joined as i32),
    };
    let v = count * field.scale.get();
    if invert { -v } else { v }
}

/// One read request: `count` registers of `table` from `start`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Read {
    /// Register table.
    pub table: Table,
    /// First register.
    pub start: u16,
    /// Registers.
    pub count: u16,
}

/// The words one tick's reads returned, by table.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ReadBack {
    /// (read, words) of each read made.
    pub blocks: Vec<(Read, Vec<u16>)>,
}

impl ReadBack {
    /// The words at `field`'s address, if a read covered it.
    pub fn field(&self, field: &Field) -> Option<&[u16]> {
        let n = usize::from(field.format.registers());
        self.word_at(field.table, field.address, n)
    }

    /// `n` words at `address` of `table`.
    pub fn word_at(&self, table: Table, address: u16, n: usize) -> Option<&[u16]> {
        self.blocks.iter().find_map(|(r, words)| {
            let off = usize::from(address.checked_sub(r.start)?);
            (r.table == table && off + n <= usize::from(r.count)).then(|| words.get(off..off + n))?
        })
    }
}

/// The reads that cover `fields`: one per table used (validation keeps each under 125).
pub fn reads<'a>(fields: impl Iterator<Item = &'a Field> + Clone) -> Vec<Read> {
    [Table::Holding, Table::Input]
        .into_iter()
        .filter_map(|table| {
            let (lo, hi) = span(fields.clone(), table)?;
            Some(Read {
                table,
                start: lo as u16,
                count: (hi - lo) as u16,
            })
        })
        .collect()
}

/// The reads a drive needs each tick: actual value, status word, fault code.
pub fn drive_reads(map: &DriveMap) -> Vec<Read> {
    reads(map.read_fields().iter())
}

/// The reads the localiser needs each tick.
pub fn localiser_reads(l: &Localiser) -> Vec<Read> {
    reads([&l.x, &l.y, &l.theta].into_iter())
}

/// What a drive's status word says.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DriveStatus {
    /// The raw word.
    pub word: u16,
    /// The fault bit is set.
    pub faulted: bool,
    /// The enabled bit is set (true when the map has no enabled bit).
    pub enabled: bool,
}

/// Reads the status word from `back`, if the map has one.
pub fn drive_status(map: &DriveMap, back: &ReadBack) -> Option<DriveStatus> {
    let s = map.status.as_ref()?;
    let word = *back.word_at(s.table, s.address, 1)?.first()?;
    let bit = |b: u8| word & (1u16 << b) != 0;
    Some(DriveStatus {
        word,
        faulted: bit(s.fault_bit),
        enabled: s.enabled_bit.is_none_or(bit),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use ferroclimb_scene::values::Positive;
    use proptest::prelude::*;

    fn field(format: Format, scale: f64) -> Field {
        Field {
            address: 10,
            table: Table::Holding,
            format,
            scale: Positive::new(scale).unwrap(),
        }
    }

    #[test]
    fn out_of_range_is_an_error_not_a_saturated_count() {
        let f = field(Format::I16, 0.01);
        assert!(encode(&f, 327.67, false).is_ok());
        assert!(encode(&f, 327.7, false).is_err());
        assert!(encode(&f, f64::NAN, false).is_err());
        assert!(encode(&field(Format::U16, 1.0), -1.0, false).is_err());
        assert_eq!(encode(&f, -0.01, false).unwrap().as_slice(), &[0xFFFF]);
    }

    #[test]
    fn thirty_two_bits_are_high_word_first() {
        let f = field(Format::I32, 1.0);
        assert_eq!(encode(&f, 65536.0 + 2.0, false).unwrap().as_slice(), &[1, 2]);
        assert_eq!(decode(&f, &[0xFFFF, 0xFFFE], false), -2.0);
    }

    #[test]
    fn reads_cover_each_table_once() {
        let a = field(Format::I32, 1.0);
        let mut b = field(Format::U16, 1.0);
        b.address = 20;
        let mut c = field(Format::I16, 1.0);
        c.table = Table::Input;
        c.address = 3;
        let r = reads([&a, &b, &c].into_iter());
        assert_eq!(
            r,
            vec![
                Read {
                    table: Table::Holding,
                    start: 10,
                    count: 11
                },
                Read {
                    table: Table::Input,
                    start: 3,
                    count: 1
                }
            ]
        );
        let back = ReadBack {
            blocks: vec![(r[0], (0..11).collect()), (r[1], vec![7])],
        };
        assert_eq!(back.field(&b), Some(&[10u16][..]));
        assert_eq!(back.field(&c), Some(&[7u16][..]));
        assert_eq!(back.field(&a), Some(&[0u16, 1][..]));
    }

    proptest! {
        /// decode ∘ encode is the value rounded to the scale, for every format and inversion.
        #[test]
        fn round_trip(v in -1.0e4f64..1.0e4, scale in 1e-4f64..1.0, fmt in 0usize..4, invert: bool) {
            let format = [Format::U16, Format::I16, Format::U32, Format::I32][fmt];
            let f = field(format, scale);
            match encode(&f, v, invert) {
                Ok(w) => {
                    let back = decode(&f, w.as_slice(), invert);
                    prop_assert!((back - v).abs() <= scale / 2.0 + 1e-9 * v.abs());
                }
                Err(_) => {
                    let count = (if invert { -v } else { v } / scale).round();
                    let fits = match format {
                        Format::U16 => (0.0..=65535.0).contains(&count),
                        Format::I16 => (-32768.0..=32767.0).contains(&count),
                        Format::U32 => (0.0..=4294967295.0).contains(&count),
                        Format::I32 => (-2147483648.0..=2147483647.0).contains(&count),
                    };
                    prop_assert!(!fits);
                }
            }
        }
    }
}
