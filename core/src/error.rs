//! The error type of every fallible call in the core.
//!
//! Errors are small `Copy` values that carry just enough to tell the caller what went wrong
//! (which size was wrong and by how much), so they cost nothing on a microcontroller and can be
//! printed with [`core::fmt::Display`] on the host.

use core::fmt;

/// What went wrong in a core call.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Error {
    /// An image dimension is zero, or width times height overflows `usize`.
    EmptyImage,
    /// The row stride is smaller than the width.
    StrideTooSmall {
        /// Pixels per row requested.
        width: usize,
        /// Elements between the starts of two rows.
        stride: usize,
    },
    /// A buffer holds fewer elements than the view or stage needs.
    BufferTooSmall {
        /// Elements needed.
        needed: usize,
        /// Elements given.
        got: usize,
    },
    /// A rectangle does not lie inside the image it refers to.
    RectOutOfBounds,
    /// A parameter lies outside the range the stage supports (e.g. a filter radius).
    ParameterOutOfRange,
    /// Two inputs that must have the same size do not.
    SizeMismatch {
        /// Width and height of the first input.
        expected: (usize, usize),
        /// Width and height of the second input.
        got: (usize, usize),
    },
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Error::EmptyImage => f.write_str("image has a zero or overflowing dimension"),
            Error::StrideTooSmall { width, stride } => {
                write!(f, "row stride {stride} is smaller than the width {width}")
            }
            Error::BufferTooSmall { needed, got } => {
                write!(f, "buffer holds {got} elements, {needed} needed")
            }
            Error::RectOutOfBounds => f.write_str("rectangle lies outside the image"),
            Error::ParameterOutOfRange => f.write_str("parameter outside the supported range"),
            Error::SizeMismatch { expected, got } => write!(
                f,
                "size mismatch: expected {}x{}, got {}x{}",
                expected.0, expected.1, got.0, got.1
            ),
        }
    }
}

impl core::error::Error for Error {}
