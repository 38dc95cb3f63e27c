//! Borrowed image views.
//!
//! An image in the core is a borrowed slice plus its width, height and row stride (in
//! elements). The constructor checks once that the slice is long enough for every row, so the
//! accessors can hand out rows and pixels without re-checking and without panicking: an
//! out-of-range coordinate gives `None`.
//!
//! The pixel type is generic: `u8` for 8-bit grey or per-channel planes, `[u8; 3]` for packed
//! RGB, `u16` for Q0.16 probability or edge maps. The number format of a given buffer is stated
//! where that buffer is produced.

use crate::{Error, Rect};

/// Checks the geometry of a view over `len` elements and returns the elements it needs.
fn required_len(len: usize, width: usize, height: usize, stride: usize) -> Result<usize, Error> {
    if width == 0 || height == 0 {
        return Err(Error::EmptyImage);
    }
    if stride < width {
        return Err(Error::StrideTooSmall { width, stride });
    }
    // The last row needs only `width` elements, not a full stride.
    let needed = (height - 1)
        .checked_mul(stride)
        .and_then(|n| n.checked_add(width))
        .ok_or(Error::EmptyImage)?;
    if len < needed {
        return Err(Error::BufferTooSmall { needed, got: len });
    }
    Ok(needed)
}

/// A read-only view of a `width` x `height` image stored row by row, `stride` elements apart.
#[derive(Clone, Copy, Debug)]
pub struct ImageView<'a, T> {
    data: &'a [T],
    width: usize,
    height: usize,
    stride: usize,
}

impl<'a, T: Copy> ImageView<'a, T> {
    /// A view over tightly packed rows (`stride == width`).
    pub fn new(data: &'a [T], width: usize, height: usize) -> Result<Self, Error> {
        Self::with_stride(data, width, height, width)
    }

    /// A view whose rows start `stride` elements apart.
    pub fn with_stride(
        data: &'a [T],
        width: usize,
        height: usize,
        stride: usize,
    ) -> Result<Self, Error> {
        let needed = required_len(data.len(), width, height, stride)?;
        Ok(Self {
            data: &data[..needed],
            width,
            height,
            stride,
        })
    }

    /// Pixels per row.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Number of rows.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Elements between the starts of two consecutive rows.
    pub fn stride(&self) -> usize {
        self.stride
    }

    /// Row `y`, exactly `width` elements long, or `None` past the last row.
    pub fn row(&self, y: usize) -> Option<&'a [T]> {
        if y >= self.height {
            return None;
        }
        let start = y * self.stride;
        self.data.get(start..start + self.width)
    }

    /// The pixel at column `x`, row `y`, or `None` outside the image.
    pub fn get(&self, x: usize, y: usize) -> Option<T> {
        if x >= self.width {
            return None;
        }
        self.row(y).map(|r| r[x])
    }

    /// The rows from top to bottom.
    pub fn rows(&self) -> impl Iterator<Item = &'a [T]> + 'a {
        let (width, stride) = (self.width, self.stride);
        self.data
            .chunks(stride)
            .take(self.height)
            .map(move |r| &r[..width])
    }

    /// A view of the part of this image inside `rect`, sharing the same memory.
    pub fn crop(&self, rect: Rect) -> Result<ImageView<'a, T>, Error> {
        if !rect.fits_in(self.width, self.height) || rect.is_empty() {
            return Err(Error::RectOutOfBounds);
        }
        let start = rect.y as usize * self.stride + rect.x as usize;
        ImageView::with_stride(
            &self.data[start..],
            rect.w as usize,
            rect.h as usize,
            self.stride,
        )
    }
}

/// A writable view of a `width` x `height` image stored row by row, `stride` elements apart.
#[derive(Debug)]
pub struct ImageViewMut<'a, T> {
    data: &'a mut [T],
    width: usize,
    height: usize,
    stride: usize,
}

impl<'a, T: Copy> ImageViewMut<'a, T> {
    /// A writable view over tightly packed rows (`stride == width`).
    pub fn new(data: &'a mut [T], width: usize, height: usize) -> Result<Self, Error> {
        Self::with_stride(data, width, height, width)
    }

    /// A writable view whose rows start `stride` elements apart.
    pub fn with_stride(
        data: &'a mut [T],
        width: usize,
        height: usize,
        stride: usize,
    ) -> Result<Self, Error> {
        let needed = required_len(data.len(), width, height, stride)?;
        Ok(Self {
            data: &mut data[..needed],
            width,
            height,
            stride,
        })
    }

    /// Pixels per row.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Number of rows.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Row `y` for writing, or `None` past the last row.
    pub fn row_mut(&mut self, y: usize) -> Option<&mut [T]> {
        if y >= self.height {
            return None;
        }
        let start = y * self.stride;
        self.data.get_mut(start..start + self.width)
    }

    /// Sets the pixel at (`x`, `y`); returns `false` (and writes nothing) outside the image.
    pub fn set(&mut self, x: usize, y: usize, value: T) -> bool {
        if x >= self.width {
            return false;
        }
        match self.row_mut(y) {
            Some(r) => {
                r[x] = value;
                true
            }
            None => false,
        }
    }

    /// Sets every pixel to `value`.
    pub fn fill(&mut self, value: T) {
        for y in 0..self.height {
            if let Some(r) = self.row_mut(y) {
                r.fill(value);
            }
        }
    }

    /// A read-only view of the same pixels.
    pub fn as_view(&self) -> ImageView<'_, T> {
        ImageView {
            data: self.data,
            width: self.width,
            height: self.height,
            stride: self.stride,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_short_buffers_and_bad_strides() {
        let data = [0u8; 11];
        assert_eq!(
            ImageView::new(&data, 4, 3).unwrap_err(),
            Error::BufferTooSmall {
                needed: 12,
                got: 11
            }
        );
        assert_eq!(
            ImageView::with_stride(&data, 4, 2, 3).unwrap_err(),
            Error::StrideTooSmall {
                width: 4,
                stride: 3
            }
        );
        assert_eq!(ImageView::new(&data, 0, 3).unwrap_err(), Error::EmptyImage);
        assert_eq!(
            ImageView::new(&data, usize::MAX, 3).unwrap_err(),
            Error::EmptyImage
        );
        // The last row of a strided view needs only `width` elements.
        assert!(ImageView::with_stride(&data, 3, 2, 8).is_ok());
    }

    #[test]
    fn crop_shares_memory_and_checks_bounds() {
        let data: [u8; 20] = core::array::from_fn(|i| i as u8);
        let img = ImageView::new(&data, 5, 4).unwrap();
        let c = img.crop(Rect::new(1, 2, 3, 2)).unwrap();
        assert_eq!(c.row(0).unwrap(), &[11, 12, 13]);
        assert_eq!(c.row(1).unwrap(), &[16, 17, 18]);
        assert_eq!(c.row(2), None);
        assert_eq!(c.get(3, 0), None);
        assert_eq!(
            img.crop(Rect::new(3, 0, 3, 1)).unwrap_err(),
            Error::RectOutOfBounds
        );
        let rows: usize = c.rows().map(|r| r.len()).sum();
        assert_eq!(rows, 6);
    }

    #[test]
    fn mutable_view_writes_only_inside() {
        let mut data = [0u16; 6];
        let mut img = ImageViewMut::new(&mut data, 3, 2).unwrap();
        assert!(img.set(2, 1, 7));
        assert!(!img.set(3, 0, 9));
        assert!(!img.set(0, 2, 9));
        assert_eq!(img.as_view().get(2, 1), Some(7));
        img.fill(1);
        assert_eq!(data, [1; 6]);
    }
}
