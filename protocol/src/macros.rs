//! `code_enum!`: a `u8` code enum of the wire format with its decoder, written once (after
//! smoltcp's `enum_with_unknown!`; an unknown code decodes to `None` rather than a variant, since
//! the protocol refuses it, `docs/protocol.md` §10).

/// Declares a `#[repr(u8)]` enum of codes and its `from_raw` decoder from the list of variants
/// with their values; `$raw` is the type the code is read from (`u8` in a frame, `u32` in a
/// parameter).
macro_rules! code_enum {
    (
        $(#[$attr:meta])*
        $vis:vis enum $name:ident : $raw:ty {
            $( $(#[$vattr:meta])* $variant:ident = $value:literal ),+ $(,)?
        }
    ) => {
        $(#[$attr])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        #[cfg_attr(feature = "defmt", derive(defmt::Format))]
        #[repr(u8)]
        $vis enum $name {
            $( $(#[$vattr])* $variant = $value ),+
        }

        impl $name {
            /// Every value, in the order of their codes' declaration.
            pub const ALL: &'static [$name] = &[$($name::$variant),+];

            /// Decodes a code; `None` for a code that names no value.
            pub const fn from_raw(v: $raw) -> Option<Self> {
                match v {
                    $( $value => Some($name::$variant), )+
                    _ => None,
                }
            }
        }
    };
}

pub(crate) use code_enum;
