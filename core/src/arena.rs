//! Carving typed buffers out of the caller's scratch bytes.
//!
//! The caller owns all memory: a `&mut [u8]` (a `static` array in firmware, a `Vec` on the
//! host). An [`Arena`] hands out aligned, zero-copy `&mut [T]` slices of it front to back,
//! through `bytemuck`'s checked casts, so the core needs no `unsafe`. Each `take` may skip up
//! to `align_of::<T>() - 1` bytes to align; [`bytes_for`] counts that worst case, so a scratch
//! sized by the sum of `bytes_for` always suffices whatever its address.

use crate::Error;
use bytemuck::Pod;

/// Bytes that `take::<T>(n)` may consume, alignment padding included.
pub const fn bytes_for<T>(n: usize) -> usize {
    n * core::mem::size_of::<T>() + core::mem::align_of::<T>() - 1
}

/// A front-to-back allocator over borrowed bytes. Nothing is ever freed; a new frame starts a
/// new arena over the same bytes.
#[derive(Debug)]
pub struct Arena<'a> {
    rest: &'a mut [u8],
    used: usize,
}

impl<'a> Arena<'a> {
    /// An arena over `buf`.
    pub fn new(buf: &'a mut [u8]) -> Self {
        Self { rest: buf, used: 0 }
    }

    /// Bytes consumed so far (the high-water mark of this arena).
    pub fn used(&self) -> usize {
        self.used
    }

    /// The bytes not handed out yet (for a stage that carves its own buffers from them).
    pub fn rest(self) -> &'a mut [u8] {
        self.rest
    }

    /// `n` zeroed elements of `T`, aligned, or `BufferTooSmall` (with the bytes still needed).
    pub fn take<T: Pod>(&mut self, n: usize) -> Result<&'a mut [T], Error> {
        let head = self.carve::<T>(n)?;
        head.fill(0);
        Self::cast(head)
    }

    /// As [`Arena::take`] without the zeroing: the elements hold whatever the bytes held
    /// (earlier stages' data, or the caller's fill). For buffers the caller writes in full
    /// before reading any of it, or hands on as scratch to a stage that carves it with
    /// [`Arena::take`]; `host/tests/scratch_contents.rs` checks that the detector's results do
    /// not depend on the scratch's contents.
    pub fn take_uncleared<T: Pod>(&mut self, n: usize) -> Result<&'a mut [T], Error> {
        let head = self.carve::<T>(n)?;
        Self::cast(head)
    }

    /// The next `n · size_of::<T>()` bytes, aligned for `T`.
    fn carve<T: Pod>(&mut self, n: usize) -> Result<&'a mut [u8], Error> {
        let buf = core::mem::take(&mut self.rest);
        let pad = buf.as_ptr().align_offset(core::mem::align_of::<T>());
        let bytes = n
            .checked_mul(core::mem::size_of::<T>())
            .ok_or(Error::BufferTooSmall {
                needed: usize::MAX,
                got: buf.len(),
            })?;
        if pad > buf.len() || buf.len() - pad < bytes {
            let got = buf.len();
            self.rest = buf;
            return Err(Error::BufferTooSmall {
                needed: pad.saturating_add(bytes),
                got,
            });
        }
        let (_, aligned) = buf.split_at_mut(pad);
        let (head, tail) = aligned.split_at_mut(bytes);
        self.rest = tail;
        self.used += pad + bytes;
        Ok(head)
    }

    /// `head` as `T`s (aligned and sized by [`Arena::carve`], so the cast does not fail).
    fn cast<T: Pod>(head: &'a mut [u8]) -> Result<&'a mut [T], Error> {
        let bytes = head.len();
        bytemuck::try_cast_slice_mut(head).map_err(|_| Error::BufferTooSmall {
            needed: bytes,
            got: 0,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn carves_aligned_buffers_and_reports_shortage() {
        let mut buf = [0xAAu8; 64];
        // Start at an odd address to force padding.
        let mut a = Arena::new(&mut buf[1..]);
        let x: &mut [u8] = a.take(3).unwrap();
        assert_eq!(x, &[0, 0, 0]);
        let y: &mut [u32] = a.take(4).unwrap();
        assert_eq!(y.as_ptr() as usize % 4, 0);
        y[3] = 7;
        assert!(a.used() <= 3 + bytes_for::<u32>(4));
        let e = a.take::<u16>(100).unwrap_err();
        assert!(matches!(e, Error::BufferTooSmall { .. }));
        // A failed take leaves the rest usable.
        assert!(a.take::<u16>(4).is_ok());
        let used = a.used();
        assert_eq!(a.rest().len(), 63 - used);
    }

    #[test]
    fn an_uncleared_take_keeps_the_bytes_and_the_alignment() {
        let mut buf = [0xAAu8; 64];
        let mut a = Arena::new(&mut buf[1..]);
        let x: &mut [u8] = a.take_uncleared(3).unwrap();
        assert_eq!(x, &[0xAA; 3]);
        let y: &mut [u32] = a.take_uncleared(4).unwrap();
        assert_eq!(y.as_ptr() as usize % 4, 0);
        assert_eq!(y, &[0xAAAA_AAAA; 4]);
        let z: &mut [u16] = a.take(2).unwrap();
        assert_eq!(z, &[0, 0]);
        assert!(matches!(
            a.take_uncleared::<u64>(100),
            Err(Error::BufferTooSmall { .. })
        ));
    }
}
