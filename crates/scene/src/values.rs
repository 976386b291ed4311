//! Numbers that validate themselves while the scene is parsed, so a bad value is reported at
//! its own line and column.

use core::fmt;

use serde::{Deserialize, Deserializer, Serialize, de::Error as _};

macro_rules! checked_real {
    ($(#[$doc:meta])* $name:ident, $expected:literal, |$v:ident| $ok:expr) => {
        $(#[$doc])*
        #[derive(Clone, Copy, Debug, PartialEq, PartialOrd, Serialize)]
        #[serde(transparent)]
        pub struct $name(f64);

        impl $name {
            /// What a valid value is, for error messages.
            pub const EXPECTED: &'static str = $expected;

            /// The value, if it is valid.
            pub fn new($v: f64) -> Option<Self> {
                ($v.is_finite() && $ok).then_some(Self($v))
            }

            /// The number.
            pub fn get(self) -> f64 {
                self.0
            }
        }

        impl<'de> Deserialize<'de> for $name {
            fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                let v = f64::deserialize(d)?;
                Self::new(v).ok_or_else(|| D::Error::custom(format!("found {v}, expected {}", $expected)))
            }
        }

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                self.0.fmt(f)
            }
        }
    };
}

checked_real!(
    /// Any finite number.
    Real, "a finite number", |v| true
);
checked_real!(
    /// A finite number > 0.
    Positive, "a finite number > 0", |v| v > 0.0
);
checked_real!(
    /// A finite number ≥ 0.
    NonNegative, "a finite number >= 0", |v| v >= 0.0
);
checked_real!(
    /// A number strictly between 0 and 1.
    Fraction, "a number with 0 < x < 1", |v| v > 0.0 && v < 1.0
);
checked_real!(
    /// A finite number > 1.
    AboveOne, "a finite number > 1", |v| v > 1.0
);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checks_and_messages() {
        assert_eq!(Positive::new(1.0).map(Positive::get), Some(1.0));
        assert!(Positive::new(0.0).is_none());
        assert!(Real::new(f64::NAN).is_none());
        assert!(Real::new(f64::INFINITY).is_none());
        assert!(Fraction::new(1.0).is_none() && Fraction::new(0.5).is_some());
        assert!(AboveOne::new(1.0).is_none() && AboveOne::new(1.7).is_some());
        let err = ron::from_str::<Fraction>("1.5").unwrap_err();
        assert_eq!(err.code.to_string(), "found 1.5, expected a number with 0 < x < 1");
    }
}
