//! Messages as bytes on a network link (the zenoh link to an operator station).
//!
//! On the host the messages cross in shared memory and iceoryx2 checks their type by name.
//! Off the host they travel as their own `#[repr(C)]` bytes, and a *tag* beside them names
//! the type, the wire version and the size, so a station built from another version is refused
//! with a clear error rather than misreading the bytes.

use crate::messages::{Heartbeat, OperatorCommand, Reset, RobotState, Status, Telemetry};

/// The version of the messages' byte layout. Raise it whenever a message type changes.
pub const WIRE_VERSION: u32 = 2;

/// A message that can cross a link as its bytes.
///
/// # Safety
/// The type is `#[repr(C)]`, has no padding bytes, and every bit pattern of its size is a
/// valid value (its fields are integers, floats and arrays of them, and [`crate::Text`]).
pub unsafe trait Wire: Copy + Send + 'static {
    /// The type's name, as iceoryx2 knows it.
    const TYPE_NAME: &'static str;
}

// SAFETY: each is `#[repr(C)]` of u64, u32, f64, arrays of them and `Text` (u32 + [u8; 124]),
// laid out without padding (`messages::tests::messages_have_no_hidden_padding` and
// `tests::sizes_have_no_padding` below).
unsafe impl Wire for RobotState {
    const TYPE_NAME: &'static str = "ferroclimb::RobotState";
}
// SAFETY: as above.
unsafe impl Wire for Telemetry {
    const TYPE_NAME: &'static str = "ferroclimb::Telemetry";
}
// SAFETY: as above.
unsafe impl Wire for Status {
    const TYPE_NAME: &'static str = "ferroclimb::Status";
}
// SAFETY: as above.
unsafe impl Wire for Heartbeat {
    const TYPE_NAME: &'static str = "ferroclimb::Heartbeat";
}
// SAFETY: as above.
unsafe impl Wire for OperatorCommand {
    const TYPE_NAME: &'static str = "ferroclimb::OperatorCommand";
}
// SAFETY: as above.
unsafe impl Wire for Reset {
    const TYPE_NAME: &'static str = "ferroclimb::Reset";
}

/// Why received bytes were not taken as a message.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WireError {
    /// The sender tagged another type, version or size.
    #[error(
        "carries `{got}` but `{expected}` was expected (every process and station must be built from the same ferroclimb version)"
    )]
    Mismatch {
        /// The tag that came.
        got: String,
        /// The tag this build expects.
        expected: String,
    },
    /// The tag matched but the bytes are not the type's size.
    #[error("carries {got} bytes for `{tag}`, which is {expected} bytes")]
    Size {
        /// The tag.
        tag: String,
        /// Bytes received.
        got: usize,
        /// The type's size.
        expected: usize,
    },
}

/// `T`'s tag: `ferroclimb::RobotState;v2;288`.
pub fn tag<T: Wire>() -> String {
    format!("{};v{WIRE_VERSION};{}", T::TYPE_NAME, std::mem::size_of::<T>())
}

/// `tag` as a message may quote it: a hostile sender's long tag is cut to 80 characters.
fn quoted(tag: &str) -> String {
    match tag.char_indices().nth(80) {
        Some((end, _)) => format!("{}…", &tag[..end]),
        None => tag.to_string(),
    }
}

/// The message's bytes.
pub fn to_bytes<T: Wire>(message: &T) -> &[u8] {
    // SAFETY: `T: Wire` has no padding, so all its bytes are initialised.
    unsafe { std::slice::from_raw_parts((message as *const T).cast::<u8>(), std::mem::size_of::<T>()) }
}

/// The message in `bytes`, if `tag` is `T`'s and the size is right.
pub fn from_bytes<T: Wire>(tag: &str, bytes: &[u8]) -> Result<T, WireError> {
    let expected = self::tag::<T>();
    if tag != expected {
        return Err(WireError::Mismatch {
            got: quoted(tag),
            expected,
        });
    }
    if bytes.len() != std::mem::size_of::<T>() {
        return Err(WireError::Size {
            tag: expected,
            got: bytes.len(),
            expected: std::mem::size_of::<T>(),
        });
    }
    // SAFETY: the length is `T`'s size and, `T: Wire`, every bit pattern is a valid `T`; the
    // read is unaligned because a network buffer has no alignment.
    Ok(unsafe { std::ptr::read_unaligned(bytes.as_ptr().cast::<T>()) })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::messages::Text;
    use proptest::prelude::*;

    #[test]
    fn sizes_have_no_padding() {
        use std::mem::size_of;
        assert_eq!(
            size_of::<Telemetry>(),
            8 * (2 + 3 + 3 + 2 + 1 + 1 + 1) + 4 + 4 + 4 + 4 + 8 * (1 + 2 + 3 + 2)
        );
        assert_eq!(size_of::<OperatorCommand>(), 8 + 8 + 4 + 4 + 128);
        assert_eq!(size_of::<Reset>(), 8 + 8 + 128);
    }

    #[test]
    fn another_type_version_or_size_is_refused() {
        let r = Reset {
            seq: 3,
            stamp_ns: 4,
            by: Text::new("station"),
        };
        let bytes = to_bytes(&r).to_vec();
        assert_eq!(from_bytes::<Reset>(&tag::<Reset>(), &bytes), Ok(r));
        let e = from_bytes::<OperatorCommand>(&tag::<Reset>(), &bytes).unwrap_err();
        assert!(e.to_string().contains("ferroclimb::Reset;v2;144"), "{e}");
        assert!(e.to_string().contains("ferroclimb::OperatorCommand;v2;152"), "{e}");
        let old = "ferroclimb::Reset;v0;144";
        assert!(matches!(
            from_bytes::<Reset>(old, &bytes),
            Err(WireError::Mismatch { .. })
        ));
        assert!(matches!(
            from_bytes::<Reset>(&tag::<Reset>(), &bytes[..100]),
            Err(WireError::Size { got: 100, .. })
        ));
        // A hostile tag is quoted only in part.
        let long = "x".repeat(5000);
        assert!(from_bytes::<Reset>(&long, &bytes).unwrap_err().to_string().len() < 400);
    }

    proptest! {
        #[test]
        fn a_state_crosses_bit_for_bit(values in prop::collection::vec(any::<u64>(), 48)) {
            let mut s = RobotState::zeroed(values[0], values[1]);
            let f = |i: usize| f64::from_bits(values[i]);
            s.pose = [f(2), f(3), f(4)];
            s.wheel_speed = std::array::from_fn(|i| f(5 + i));
            s.joint_q = std::array::from_fn(|i| f(11 + i));
            s.magnet_pull = std::array::from_fn(|i| f(16 + i));
            s.lidar_range = f(22);
            s.applied = values[23];
            let back: RobotState = from_bytes(&tag::<RobotState>(), to_bytes(&s)).unwrap();
            // Bits, not values: NaNs must cross unchanged.
            prop_assert_eq!(to_bytes(&back), to_bytes(&s));
        }
    }
}
