//! Which attributes of a payload a span interpolates. A textured payload has slots that most
//! materials never read (the object-space point of solid textures, uv set 1, the vertex
//! colour); each one left out saves its plane per triangle and its evaluation per lane.

use std::ops::Range;

/// A set of payload attributes, bit k for attribute k (payloads of up to 32 attributes; the
/// rest are always in). Attributes left out keep whatever the span held: the shader must not
/// read them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Interpolated(u32);

impl Interpolated {
    /// Every attribute.
    pub const ALL: Self = Self(u32::MAX);
    /// No attribute.
    pub const NONE: Self = Self(0);

    /// The attributes of `range`.
    #[must_use]
    pub const fn of(range: Range<usize>) -> Self {
        let (start, end) = (range.start, range.end);
        if start >= end || start >= 32 {
            return Self::NONE;
        }
        let below_end = if end >= 32 { u32::MAX } else { (1 << end) - 1 };
        Self(below_end & !((1 << start) - 1))
    }

    /// These and the attributes of `range`.
    #[must_use]
    pub const fn with(self, range: Range<usize>) -> Self {
        Self(self.0 | Self::of(range).0)
    }

    /// These and, when `cond`, the attributes of `range`.
    #[must_use]
    pub const fn with_if(self, cond: bool, range: Range<usize>) -> Self {
        if cond { self.with(range) } else { self }
    }

    /// Whether attribute `k` is interpolated.
    #[must_use]
    #[inline(always)]
    pub const fn contains(self, k: usize) -> bool {
        k >= 32 || self.0 & (1 << k) != 0
    }

    /// Whether every attribute of `range` is interpolated.
    #[must_use]
    pub const fn contains_all(self, range: Range<usize>) -> bool {
        let r = Self::of(range);
        self.0 & r.0 == r.0
    }
}

impl Default for Interpolated {
    fn default() -> Self {
        Self::ALL
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_hold_exactly_their_attributes() {
        let set = Interpolated::of(0..6).with(10..13);
        let held: Vec<usize> = (0..16).filter(|&k| set.contains(k)).collect();
        assert_eq!(held, [0, 1, 2, 3, 4, 5, 10, 11, 12]);
        assert!(set.contains_all(0..6) && set.contains_all(10..13));
        assert!(!set.contains_all(5..7));
        assert_eq!(Interpolated::of(3..3), Interpolated::NONE);
        assert!((0..40).all(|k| Interpolated::ALL.contains(k)));
        assert!((0..32).all(|k| Interpolated::of(0..32).contains(k)));
        assert_eq!(Interpolated::NONE.with_if(false, 0..4), Interpolated::NONE);
        assert_eq!(
            Interpolated::NONE.with_if(true, 0..4),
            Interpolated::of(0..4)
        );
    }
}
