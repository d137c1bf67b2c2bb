//! How often the batched area-light sum's shortcuts decide S_i ([`super::region`]'s image-tile
//! quads, [`super::owners`]' span tests) and how often the depth test runs lane by lane: the
//! counts that show where a shadowed frame's time goes. Each thread adds into its own
//! [`PendingCounts`], tagged with the shading pass, and hands them to the pass's
//! [`ShortcutTally`] when it moves to another pass or when the pass ends, so counting costs no
//! shared write per span.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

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

    /// Adds `o`, field by field.
    #[inline(always)]
    pub fn add(&mut self, o: &Self) {
        self.quads += o.quads;
        self.quad_samples_lit += o.quad_samples_lit;
        self.quad_samples_dark += o.quad_samples_dark;
        self.span_samples += o.span_samples;
        self.by_quad += o.by_quad;
        self.span_lit += o.span_lit;
        self.span_dark += o.span_dark;
        self.looked_up += o.looked_up;
        self.lanes += o.lanes;
    }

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

/// The tallies of the passes being shaded, by pass number (> 0): a thread's pending counts
/// name their pass by number, so the thread-local holding them has nothing to drop and is
/// reached without a state check per span.
static OPEN: Mutex<Vec<(u64, Arc<ShortcutTally>)>> = Mutex::new(Vec::new());

impl ShortcutTally {
    /// A new tally for pass `pass` (> 0), open to the threads' [`PendingCounts`] until
    /// [`Self::close`].
    #[must_use]
    pub fn open(pass: u64) -> Arc<Self> {
        let tally = Arc::new(Self::default());
        lock_open().push((pass, Arc::clone(&tally)));
        tally
    }

    /// Stops taking counts for pass `pass` (what a thread still holds for it is dropped).
    pub fn close(pass: u64) {
        lock_open().retain(|(p, _)| *p != pass);
    }

    /// Adds `c` (a thread's counts, handed over once).
    fn add(&self, c: &ShortcutCounts) {
        for (sum, v) in self.sums.iter().zip(c.to_array()) {
            sum.fetch_add(v, Ordering::Relaxed);
        }
    }

    /// The counts handed over so far (every thread's, once each has flushed its
    /// [`PendingCounts`]).
    #[must_use]
    pub fn total(&self) -> ShortcutCounts {
        ShortcutCounts::from_array(self.sums.each_ref().map(|s| s.load(Ordering::Relaxed)))
    }
}

/// The open tallies (a panic while holding the lock leaves them usable: plain adds).
fn lock_open() -> std::sync::MutexGuard<'static, Vec<(u64, Arc<ShortcutTally>)>> {
    OPEN.lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// One thread's counts not yet handed to their pass's [`ShortcutTally`]: the spans add into
/// it, and it is handed over once, when the thread counts for another pass or when the pass
/// ends, so counting costs no shared write per span.
#[derive(Clone, Copy, Debug)]
pub struct PendingCounts {
    /// The pass they belong to (0: none).
    pass: u64,
    counts: ShortcutCounts,
}

impl PendingCounts {
    /// Nothing pending (a thread-local's initial value needs a `const`).
    pub const EMPTY: Self = Self {
        pass: 0,
        counts: ShortcutCounts::ZERO,
    };

    /// The counts to add to for pass `pass` (what was pending for another pass is handed to
    /// it first).
    #[inline(always)]
    pub fn of(&mut self, pass: u64) -> &mut ShortcutCounts {
        if self.pass != pass {
            self.flush();
            self.pass = pass;
        }
        &mut self.counts
    }

    /// Hands what is pending to its pass, if still open, and clears it.
    pub fn flush(&mut self) {
        if self.pass != 0 && self.counts != ShortcutCounts::ZERO {
            let open = lock_open();
            if let Some((_, tally)) = open.iter().find(|(p, _)| *p == self.pass) {
                tally.add(&self.counts);
            }
        }
        *self = Self::EMPTY;
    }
}

#[cfg(test)]
mod tests {
    use std::cell::RefCell;

    use rayon::prelude::*;

    use super::*;

    thread_local! {
        static PENDING: RefCell<PendingCounts> = const { RefCell::new(PendingCounts::EMPTY) };
    }

    /// Two passes counted at once on the same threads, each thread's counts pending between
    /// them: each pass gets exactly its own adds once every thread has flushed.
    #[test]
    fn each_pass_gets_its_own_counts_from_every_thread() {
        // (Pass numbers no shading pass of this process takes.)
        let (pa, pb) = (u64::MAX - 1, u64::MAX - 2);
        let (a, b) = (ShortcutTally::open(pa), ShortcutTally::open(pb));
        (0..10_000u64).into_par_iter().for_each(|i| {
            let p = if i % 3 == 0 { pa } else { pb };
            PENDING.with_borrow_mut(|pending| {
                let c = pending.of(p);
                c.lanes += i;
                c.quads += 1;
            });
        });
        rayon::broadcast(|_| PENDING.with_borrow_mut(PendingCounts::flush));
        PENDING.with_borrow_mut(PendingCounts::flush);
        ShortcutTally::close(pa);
        ShortcutTally::close(pb);
        let (ca, cb) = (a.total(), b.total());
        let sum = |r: u64| (0..10_000u64).filter(|i| i % 3 == r).sum::<u64>();
        assert_eq!(ca.quads, 3334);
        assert_eq!(cb.quads, 6666);
        assert_eq!(ca.lanes, sum(0));
        assert_eq!(cb.lanes, sum(1) + sum(2));
        assert_eq!(ca.span_samples + cb.span_samples, 0);
        // A closed pass takes no more.
        PENDING.with_borrow_mut(|pending| pending.of(pa).quads += 1);
        PENDING.with_borrow_mut(PendingCounts::flush);
        assert_eq!(a.total().quads, 3334);
    }
}
