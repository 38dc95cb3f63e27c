//! Exact division by a divisor fixed for a whole pass: one multiplication and shifts per
//! value instead of a hardware division (which does not vectorise and costs tens of cycles).
//! Used where a map is divided pixel by pixel by a value known only at run time.

/// Division of 32-bit numerators by a fixed divisor `d ≥ 1` with a multiplication and shifts
/// (Granlund and Montgomery, "Division by invariant integers using multiplication", 1994, the
/// round-up method with an added correction). For `d ≥ 2`, with `l = ⌈log2 d⌉` and
/// `mul = ⌊2^32 · (2^l − d) / d⌋ + 1` (below 2^32), `t = (n · mul) >> 32` and
/// `⌊n / d⌋ = (t + ((n − t) >> 1)) >> (l − 1)` for every `n < 2^32`. For `d = 1` the
/// multiplier and both shifts are 0, so the same formula gives `n`.
#[derive(Clone, Copy, Debug)]
pub struct Divider {
    mul: u32,
    /// 1, or 0 for `d = 1`.
    first: u32,
    /// `l − 1`, or 0 for `d = 1`.
    shift: u32,
}

impl Divider {
    /// The divider of `d`; `None` for 0.
    pub fn new(d: u32) -> Option<Self> {
        match d {
            0 => None,
            1 => Some(Self {
                mul: 0,
                first: 0,
                shift: 0,
            }),
            _ => {
                let l = 32 - (d - 1).leading_zeros();
                let mul = ((((1u64 << l) - u64::from(d)) << 32) / u64::from(d) + 1) as u32;
                Some(Self {
                    mul,
                    first: 1,
                    shift: l - 1,
                })
            }
        }
    }

    /// `⌊n / d⌋`.
    #[inline(always)]
    pub fn div(&self, n: u32) -> u32 {
        let t = ((u64::from(n) * u64::from(self.mul)) >> 32) as u32;
        (t + ((n - t) >> self.first)) >> self.shift
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn divider_is_the_exact_quotient() {
        // Every divisor normalise_max uses with every value it can meet (v ≤ max), whole for
        // divisors up to 4096 and at both ends and on a stride above; then extreme numerators
        // of other divisors.
        for m in 2u32..65535 {
            let d = Divider::new(m).unwrap();
            let check = |v: u32| {
                let n = v * 65535 + m / 2;
                assert_eq!(d.div(n), n / m, "{n} / {m}");
            };
            if m <= 4096 {
                (0..=m).for_each(check);
            } else {
                (0..64)
                    .chain(m - 64..=m)
                    .chain((0..m).step_by(97))
                    .for_each(check);
            }
        }
        assert!(Divider::new(0).is_none());
        for m in [
            1u32,
            2,
            3,
            7,
            641,
            65535,
            65536,
            1 << 20,
            0x7fff_ffff,
            u32::MAX,
        ] {
            let d = Divider::new(m).unwrap();
            for n in [0u32, 1, m - 1, m, m.wrapping_add(1), u32::MAX - 1, u32::MAX] {
                assert_eq!(d.div(n), n / m, "{n} / {m}");
            }
        }
    }
}
