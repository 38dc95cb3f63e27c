//! Integer rectangles in pixel coordinates.
//!
//! A [`Rect`] is the half-open pixel range `x..x+w`, `y..y+h`. Intersection-over-union is
//! returned as an exact ratio of integers so that comparisons against a threshold are integer
//! comparisons and identical on every target.

/// An axis-aligned rectangle: top-left corner (`x`, `y`), width `w`, height `h`, in pixels.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub struct Rect {
    /// Left column.
    pub x: u32,
    /// Top row.
    pub y: u32,
    /// Width in pixels.
    pub w: u32,
    /// Height in pixels.
    pub h: u32,
}

impl Rect {
    /// A rectangle from its top-left corner and size.
    pub const fn new(x: u32, y: u32, w: u32, h: u32) -> Self {
        Self { x, y, w, h }
    }

    /// One past the right column, widened so it cannot overflow.
    pub const fn right(&self) -> u64 {
        self.x as u64 + self.w as u64
    }

    /// One past the bottom row, widened so it cannot overflow.
    pub const fn bottom(&self) -> u64 {
        self.y as u64 + self.h as u64
    }

    /// Pixels covered.
    pub const fn area(&self) -> u64 {
        self.w as u64 * self.h as u64
    }

    /// True when the rectangle covers no pixel.
    pub const fn is_empty(&self) -> bool {
        self.w == 0 || self.h == 0
    }

    /// True when the rectangle lies inside a `width` x `height` image.
    pub fn fits_in(&self, width: usize, height: usize) -> bool {
        self.right() <= width as u64 && self.bottom() <= height as u64
    }

    /// The overlap of two rectangles, or `None` when they share no pixel.
    pub fn intersection(&self, other: &Rect) -> Option<Rect> {
        let x0 = self.x.max(other.x);
        let y0 = self.y.max(other.y);
        let x1 = self.right().min(other.right());
        let y1 = self.bottom().min(other.bottom());
        if x1 <= x0 as u64 || y1 <= y0 as u64 {
            return None;
        }
        Some(Rect::new(
            x0,
            y0,
            (x1 - x0 as u64) as u32,
            (y1 - y0 as u64) as u32,
        ))
    }

    /// Intersection over union as (intersection area, union area); `(0, 0)` for two empty
    /// rectangles.
    pub fn iou_ratio(&self, other: &Rect) -> (u64, u64) {
        let inter = self.intersection(other).map_or(0, |r| r.area());
        (inter, self.area() + other.area() - inter)
    }

    /// True when IoU ≥ `num / den`, decided exactly in integers.
    pub fn iou_at_least(&self, other: &Rect, num: u64, den: u64) -> bool {
        let (i, u) = self.iou_ratio(other);
        // i/u >= num/den  <=>  i*den >= num*u; areas are below 2^64 and the factors small.
        (i as u128) * (den as u128) >= (num as u128) * (u as u128)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn intersection_and_iou_by_hand() {
        let a = Rect::new(0, 0, 10, 10);
        let b = Rect::new(5, 0, 10, 10);
        assert_eq!(a.intersection(&b), Some(Rect::new(5, 0, 5, 10)));
        // 50 / (100 + 100 - 50) = 1/3
        assert_eq!(a.iou_ratio(&b), (50, 150));
        assert!(a.iou_at_least(&b, 1, 3));
        assert!(!a.iou_at_least(&b, 34, 100));
        // Touching edges share no pixel.
        assert_eq!(a.intersection(&Rect::new(10, 0, 3, 3)), None);
        assert_eq!(a.iou_ratio(&Rect::new(10, 0, 3, 3)), (0, 109));
    }

    #[test]
    fn extreme_coordinates_do_not_overflow() {
        let a = Rect::new(u32::MAX - 1, u32::MAX - 1, u32::MAX, u32::MAX);
        assert!(!a.fits_in(usize::MAX, 10));
        assert_eq!(a.intersection(&Rect::new(0, 0, 5, 5)), None);
    }
}
