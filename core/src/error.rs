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
    /// A model bundle is invalid.
    Model(ModelError),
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
            Error::Model(e) => write!(f, "model: {e}"),
            Error::SizeMismatch { expected, got } => write!(
                f,
                "size mismatch: expected {}x{}, got {}x{}",
                expected.0, expected.1, got.0, got.1
            ),
        }
    }
}

impl core::error::Error for Error {}

impl From<ModelError> for Error {
    fn from(e: ModelError) -> Self {
        Error::Model(e)
    }
}

/// What is wrong with a model bundle (`.todm`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ModelError {
    /// The file does not start with the bundle magic: not a tod model.
    BadMagic,
    /// A format major version this build cannot read.
    UnsupportedVersion {
        /// Major version in the file.
        major: u16,
        /// Minor version in the file.
        minor: u16,
    },
    /// Header flags this build does not know.
    UnknownFlags(u32),
    /// The file is shorter than its header says.
    Truncated {
        /// Bytes the header promises.
        needed: usize,
        /// Bytes present.
        got: usize,
    },
    /// The file is longer than its header says.
    TrailingBytes {
        /// Bytes the header promises.
        expected: usize,
        /// Bytes present.
        got: usize,
    },
    /// The header or section table does not match its checksum.
    HeaderChecksum,
    /// A section lies outside the file, overlaps another or is misaligned.
    SectionOutOfBounds {
        /// The section's tag.
        tag: [u8; 4],
    },
    /// A section does not match its checksum.
    SectionChecksum {
        /// The section's tag.
        tag: [u8; 4],
    },
    /// Two sections have the same tag.
    DuplicateSection {
        /// The repeated tag.
        tag: [u8; 4],
    },
    /// A section the caller needs is absent.
    MissingSection {
        /// The missing tag.
        tag: [u8; 4],
    },
    /// A section's contents are inconsistent (an index out of range, a bad size).
    Malformed {
        /// The section's tag.
        tag: [u8; 4],
        /// What is wrong.
        what: &'static str,
    },
}

/// Writes a tag as text when it is printable ASCII.
fn write_tag(f: &mut fmt::Formatter<'_>, tag: &[u8; 4]) -> fmt::Result {
    for &b in tag {
        if b.is_ascii_graphic() {
            write!(f, "{}", b as char)?;
        } else {
            write!(f, "\\x{b:02x}")?;
        }
    }
    Ok(())
}

impl fmt::Display for ModelError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ModelError::BadMagic => f.write_str("not a tod model bundle (bad magic)"),
            ModelError::UnsupportedVersion { major, minor } => write!(
                f,
                "bundle format version {major}.{minor} is not supported (this build reads {}.x)",
                crate::bundle::FORMAT_MAJOR
            ),
            ModelError::UnknownFlags(x) => write!(f, "unknown bundle flags {x:#x}"),
            ModelError::Truncated { needed, got } => {
                write!(f, "bundle truncated: {got} bytes, {needed} expected")
            }
            ModelError::TrailingBytes { expected, got } => {
                write!(f, "bundle has {got} bytes, its header says {expected}")
            }
            ModelError::HeaderChecksum => f.write_str("bundle header checksum mismatch"),
            ModelError::SectionOutOfBounds { tag } => {
                f.write_str("section ")?;
                write_tag(f, tag)?;
                f.write_str(" lies outside the file, overlaps another or is misaligned")
            }
            ModelError::SectionChecksum { tag } => {
                f.write_str("section ")?;
                write_tag(f, tag)?;
                f.write_str(" checksum mismatch (corrupt file)")
            }
            ModelError::DuplicateSection { tag } => {
                f.write_str("section ")?;
                write_tag(f, tag)?;
                f.write_str(" appears twice")
            }
            ModelError::MissingSection { tag } => {
                f.write_str("bundle has no section ")?;
                write_tag(f, tag)
            }
            ModelError::Malformed { tag, what } => {
                f.write_str("section ")?;
                write_tag(f, tag)?;
                write!(f, ": {what}")
            }
        }
    }
}

impl core::error::Error for ModelError {}
