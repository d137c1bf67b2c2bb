//! Where a BVH build's time goes, phase by phase: `ray_bench --anchor` prints them beside the
//! tree's SAH cost and the nodes and triangles a ray tests, so a faster build that makes rays
//! slower shows.

use std::time::Instant;

/// Milliseconds each phase of the last [`super::SceneBvh::build`] (or refit) took (wall time).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BuildPhases {
    /// The triangles' boxes (the PLOC builder's input).
    pub boxes: f64,
    /// obvhs's PLOC binary tree.
    pub ploc: f64,
    /// obvhs's reinsertion optimiser over it.
    pub reinsertion: f64,
    /// The greedy collapse to eight-wide nodes.
    pub collapse: f64,
    /// The leaf slots' batch triangle indices, copied in leaf order.
    pub slot_order: f64,
    /// The quantised and decoded nodes, bottom up.
    pub requantise: f64,
    /// The leaf blocks.
    pub leaf_blocks: f64,
    /// The rest: depth, cost, the topology a refit compares, the detail polygons.
    pub rest: f64,
}

impl BuildPhases {
    /// The phases' names and milliseconds, in build order.
    #[must_use]
    pub fn named(&self) -> [(&'static str, f64); 8] {
        [
            ("boxes", self.boxes),
            ("ploc", self.ploc),
            ("reinsertion", self.reinsertion),
            ("collapse", self.collapse),
            ("slot_order", self.slot_order),
            ("requantise", self.requantise),
            ("leaf_blocks", self.leaf_blocks),
            ("rest", self.rest),
        ]
    }
}

/// A stopwatch read phase by phase.
pub(crate) struct Laps(Instant);

impl Laps {
    pub(crate) fn start() -> Self {
        Self(Instant::now())
    }

    /// Milliseconds since the last lap (or the start).
    pub(crate) fn lap(&mut self) -> f64 {
        let now = Instant::now();
        let ms = (now - self.0).as_secs_f64() * 1e3;
        self.0 = now;
        ms
    }
}
