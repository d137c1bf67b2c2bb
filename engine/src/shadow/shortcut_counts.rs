//! How often the batched area-light sum's shortcuts decide S_i ([`super::region`]'s image-tile
//! quads, [`super::owners`]' span tests) and how often the depth test runs lane by lane: the
//! counts that show where a shadowed frame's time goes. Each thread adds into its own tally,
//! tagged with the shading pass, and hands it to the pass when it moves to another pass or
//! when the pass ends ([`ShortcutTally::finish`]), so counting costs no shared write per span.

use std::cell::RefCell;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use crate::report::RenderCounts;

/// One pass's counts (or one span's share of them).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ShortcutCounts {
    /// (image tile, triangle) quads cast onto a triangle's plane and tested.
    pub quads: u64,
    /// Area samples a quad decided lit (summed over the quads).
    pub quad_samples_lit: u64,
    /// Area samples a quad decided shadowed.
    pub quad_samples_dark: u64,
    /// (span, area sample) pairs with a lane facing the sample (S_i asked for).
    pub span_samples: u64,
    /// Of those, decided by the span's image-tile quad (no test of the span's own).
    pub by_quad: u64,
    /// Decided lit by the span's own tile test (per span and cube face).
    pub span_lit: u64,
    /// Decided shadowed by the span's own tile test.
    pub span_dark: u64,
    /// Tested lane by lane (per span and cube face).
    pub looked_up: u64,
    /// Lanes tested: projection, bias and one or four texel reads each ([`super::ShadowFilter`]).
    pub lanes: u64,
}

impl ShortcutCounts {
    const FIELDS: usize = 9;

    /// No counts (the thread-local's initial value needs a `const`).
    const ZERO: Self = Self {
        quads: 0,
        quad_samples_lit: 0,
        quad_samples_dark: 0,
        span_samples: 0,
        by_quad: 0,
        span_lit: 0,
        span_dark: 0,
        looked_up: 0,
        lanes: 0,
    };

    /// The report's names of the fields, in [`Self::to_array`]'s order.
    const NAMES: [&'static str; Self::FIELDS] = [
        "shadow_quads",
        "shadow_quad_samples_lit",
        "shadow_quad_samples_dark",
        "shadow_span_samples",
        "shadow_span_samples_by_quad",
        "shadow_span_samples_lit",
        "shadow_span_samples_dark",
        "shadow_span_samples_looked_up",
        "shadow_lane_lookups",
    ];

    fn to_array(self) -> [u64; Self::FIELDS] {
        [
            self.quads,
            self.quad_samples_lit,
            self.quad_samples_dark,
            self.span_samples,
            self.by_quad,
            self.span_lit,
            self.span_dark,
            self.looked_up,
            self.lanes,
        ]
    }

    fn from_array(a: [u64; Self::FIELDS]) -> Self {
        let [
            quads,
            quad_samples_lit,
            quad_samples_dark,
            span_samples,
            by_quad,
            span_lit,
            span_dark,
            looked_up,
            lanes,
        ] = a;
        Self {
            quads,
            quad_samples_lit,
            quad_samples_dark,
            span_samples,
            by_quad,
            span_lit,
            span_dark,
            looked_up,
            lanes,
        }
    }

    /// Adds `o`.
    #[inline(always)]
    pub fn add(&mut self, o: &Self) {
        let (mut a, b) = (self.to_array(), o.to_array());
        for (a, b) in a.iter_mut().zip(b) {
            *a += b;
        }
        *self = Self::from_array(a);
    }

    /// Into `counts` as `shadow_quads`, `shadow_quad_samples_lit`, `shadow_quad_samples_dark`,
    /// `shadow_span_samples`, `shadow_span_samples_by_quad`, `shadow_span_samples_lit`,
    /// `shadow_span_samples_dark`, `shadow_span_samples_looked_up` and `shadow_lane_lookups`.
    pub fn record(&self, counts: &mut RenderCounts) {
        for (name, value) in Self::NAMES.into_iter().zip(self.to_array()) {
            counts.set(name, value);
        }
    }
}

/// The counts of one shading pass, added by every thread that shades for it.
#[derive(Debug, Default)]
pub struct ShortcutTally {
    sums: [AtomicU64; ShortcutCounts::FIELDS],
}

thread_local! {
    /// This thread's counts not yet handed over, and the pass they belong to.
    static LOCAL: RefCell<(Option<Arc<ShortcutTally>>, ShortcutCounts)> =
        const { RefCell::new((None, ShortcutCounts::ZERO)) };
}

impl ShortcutTally {
    /// Adds `c` to this thread's counts for the pass of `tally`.
    #[inline]
    pub fn add(tally: &Arc<Self>, c: &ShortcutCounts) {
        LOCAL.with_borrow_mut(|(owner, local)| {
            if !owner.as_ref().is_some_and(|o| Arc::ptr_eq(o, tally)) {
                flush(owner, local);
                *owner = Some(Arc::clone(tally));
            }
            local.add(c);
        });
    }

    /// The pass's counts, once every thread of the pool it ran on (rayon's current pool) has
    /// handed over what it holds.
    #[must_use]
    pub fn finish(&self) -> ShortcutCounts {
        rayon::broadcast(|_| LOCAL.with_borrow_mut(|(owner, local)| flush(owner, local)));
        // The calling thread may have shaded too (outside the pool).
        LOCAL.with_borrow_mut(|(owner, local)| flush(owner, local));
        ShortcutCounts::from_array(self.sums.each_ref().map(|s| s.load(Ordering::Relaxed)))
    }
}

/// Hands `local` to the pass it belongs to and clears it.
fn flush(owner: &mut Option<Arc<ShortcutTally>>, local: &mut ShortcutCounts) {
    if let Some(o) = owner.take() {
        for (sum, v) in o.sums.iter().zip(local.to_array()) {
            sum.fetch_add(v, Ordering::Relaxed);
        }
    }
    *local = ShortcutCounts::ZERO;
}

#[cfg(test)]
mod tests {
    use rayon::prelude::*;

    use super::*;

    /// Two passes counted at once on the same threads: each gets exactly its own adds.
    #[test]
    fn each_pass_gets_its_own_counts_from_every_thread() {
        let (a, b) = (
            Arc::new(ShortcutTally::default()),
            Arc::new(ShortcutTally::default()),
        );
        (0..10_000u64).into_par_iter().for_each(|i| {
            let t = if i % 3 == 0 { &a } else { &b };
            ShortcutTally::add(
                t,
                &ShortcutCounts {
                    lanes: i,
                    quads: 1,
                    ..ShortcutCounts::default()
                },
            );
        });
        let (ca, cb) = (a.finish(), b.finish());
        let sum = |r: u64| (0..10_000u64).filter(|i| i % 3 == r).sum::<u64>();
        assert_eq!(ca.quads, 3334);
        assert_eq!(cb.quads, 6666);
        assert_eq!(ca.lanes, sum(0));
        assert_eq!(cb.lanes, sum(1) + sum(2));
        assert_eq!(ca.span_samples + cb.span_samples, 0);
    }
}
