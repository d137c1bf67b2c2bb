//! S_i decided once per image tile and triangle instead of once per span: what one tile of the
//! image (the rasterizer's [`TILE`] square) shows of a triangle lies in the convex quad where
//! the tile's corners, cast from the eye, meet the triangle's plane, so the shadow map's tiles
//! can decide each area sample for all of it at once ([`ShadowMaps::decided_for_polygon`]),
//! and the spans inside it skip their own test. A sample the tile's quad leaves open (a
//! shadow's edge or another surface within reach of part of it) is tried again on the quad
//! of the tile's quarter (16 x 16 pixels) and of its 8 x 8 cell holding the span, each the
//! first time a span of the triangle falls in it. The decisions are the spans' own (the same
//! bounds over a larger hull), kept per thread for the few triangles a tile is resolving.

use std::cell::RefCell;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use glam::{Mat3, Mat4, Vec3};

use super::maps::ShadowMaps;
use super::shortcut_counts::{PendingCounts, ShortcutCounts, ShortcutTally};
use crate::batch::WorldBatch;
use crate::lighting::SceneLights;
use crate::raster::tiles::TILE;
use crate::report::RenderCounts;
use crate::scene::View;

/// The casting of image tiles onto triangles' planes for one frame's shading pass, and the
/// pass's counts of what the shortcuts decided (open while it lives).
#[derive(Debug)]
pub struct TileRegions {
    /// Rotation of `world_from_view`.
    rotation: Mat3,
    view_from_clip: Mat4,
    eye: Vec3,
    forward: Vec3,
    orthographic: bool,
    width: u32,
    height: u32,
    /// Tiles across the image.
    across: u32,
    /// This pass's number: a thread's cached decisions of an earlier pass are not reused.
    pass: u64,
    /// [`TILE_REGIONS`] when the pass began.
    enabled: bool,
    /// What the quads and the span tests decided in this pass.
    tally: Arc<ShortcutTally>,
}

/// Whether shading passes decide per image tile (they give the same bits either way; the
/// equivalence test turns it off to compare).
#[doc(hidden)]
pub static TILE_REGIONS: AtomicBool = AtomicBool::new(true);

/// Numbers the shading passes ([`TileRegions::pass`]).
static PASSES: AtomicU64 = AtomicU64::new(1);

/// Pixels across a quarter of a tile and across a cell.
const QUARTER: u32 = TILE / 2;
/// Pixels across a cell (a span's width: a span starting on a multiple of it fits in one).
const CELL: u32 = TILE / 4;

/// Bit k of `lit` (`dark`) set where area sample k is 1 (0) at every point of a quad.
#[derive(Clone, Copy, Default)]
struct Decided {
    lit: u64,
    dark: u64,
}

impl Decided {
    const NONE: Self = Self { lit: 0, dark: 0 };
}

/// One (tile, triangle)'s decisions: the tile's, its quarters' and its cells' (each level
/// only for the samples the level above left open), `quarters` and `cells` bit q set once
/// part q is decided.
#[derive(Clone, Copy, Default)]
struct Entry {
    pass: u64,
    tile: u32,
    source: u32,
    /// Spans seen before deciding: a triangle showing one span in a tile is not worth a quad.
    seen: u32,
    decided: bool,
    whole: Decided,
    /// The samples casting shadows that `whole` leaves open.
    open: u64,
    quarters: u8,
    quarter: [Decided; 4],
    cells: u16,
    cell: [Decided; 16],
}

impl Entry {
    /// Of no pass (passes are numbered from 1).
    const NONE: Self = Self {
        pass: 0,
        tile: 0,
        source: 0,
        seen: 0,
        decided: false,
        whole: Decided::NONE,
        open: 0,
        quarters: 0,
        quarter: [Decided::NONE; 4],
        cells: 0,
        cell: [Decided::NONE; 16],
    };
}

/// Triangles kept per thread: a tile resolves row by row, its triangles interleaved.
const ENTRIES: usize = 8;

/// What a thread keeps between the spans it shades: the decisions of the last [`ENTRIES`]
/// (tile, triangle) pairs and its counts not yet handed to their pass, in one thread-local
/// so that a span reaches both through one access.
struct ThreadRegions {
    cache: [Entry; ENTRIES],
    next: usize,
    pending: PendingCounts,
}

thread_local! {
    static STATE: RefCell<ThreadRegions> = const {
        RefCell::new(ThreadRegions {
            cache: [Entry::NONE; ENTRIES],
            next: 0,
            pending: PendingCounts::EMPTY,
        })
    };
}

impl TileRegions {
    /// For one shading pass of `view`.
    #[must_use]
    pub fn new(view: &View) -> Self {
        let pass = PASSES.fetch_add(1, Ordering::Relaxed);
        Self {
            rotation: Mat3::from(view.world_from_view.matrix3),
            view_from_clip: view.view_from_clip,
            eye: view.eye,
            forward: view.forward,
            orthographic: view.orthographic,
            width: view.width,
            height: view.height,
            across: view.width.div_ceil(TILE),
            pass,
            enabled: TILE_REGIONS.load(Ordering::Relaxed),
            tally: ShortcutTally::open(pass),
        }
    }

    /// Records the pass's counts ([`ShortcutCounts::record`]), once every thread of the pool
    /// it ran on (rayon's current pool) has handed over what it holds; after the pass.
    pub fn record(&self, counts: &mut RenderCounts) {
        let flush = || STATE.with_borrow_mut(|s| s.pending.flush());
        rayon::broadcast(|_| flush());
        // The calling thread may have shaded too (outside the pool).
        flush();
        self.tally.total().record(counts);
    }

    /// Where the corners of the image tile holding pixel `(x, y)`, widened by a pixel each
    /// way (for the rounding of interpolated positions), meet the plane of triangle
    /// `source`, in world space; `None` where a corner's ray misses it ahead of the eye or
    /// meets it within 0.6 degrees of grazing.
    #[must_use]
    pub fn quad(&self, world: &WorldBatch, x: u32, y: u32, source: u32) -> Option<[Vec3; 4]> {
        self.square_quad(world, (x, y), TILE, source)
    }

    /// [`Self::quad`] for the square of `side` pixels (dividing [`TILE`]) holding `(x, y)`.
    #[must_use]
    fn square_quad(
        &self,
        world: &WorldBatch,
        (x, y): (u32, u32),
        side: u32,
        source: u32,
    ) -> Option<[Vec3; 4]> {
        let [a, b, c] = world
            .triangles
            .get(source as usize)?
            .map(|i| world.positions[i as usize]);
        let n = (b - a).cross(c - a).try_normalize()?;
        let (x0, y0) = (
            (x / side * side) as f32 - 1.0,
            (y / side * side) as f32 - 1.0,
        );
        let x1 = ((x / side + 1) * side).min(self.width) as f32 + 1.0;
        let y1 = ((y / side + 1) * side).min(self.height) as f32 + 1.0;
        let (w, h) = (self.width as f32, self.height as f32);
        let mut quad = [Vec3::ZERO; 4];
        for (q, (px, py)) in quad
            .iter_mut()
            .zip([(x0, y0), (x1, y0), (x1, y1), (x0, y1)])
        {
            // The pixel's normalised device coordinates, into the view (any depth on the ray).
            let ndc = Vec3::new(2.0 * px / w - 1.0, 1.0 - 2.0 * py / h, 0.5);
            let p = self.rotation * self.view_from_clip.project_point3(ndc);
            let (origin, dir) = if self.orthographic {
                (self.eye + p, self.forward)
            } else {
                (self.eye, p.try_normalize()?)
            };
            let cos = n.dot(dir);
            if cos.abs() < 0.01 {
                return None;
            }
            let t = n.dot(a - origin) / cos;
            if !t.is_finite() || (!self.orthographic && t <= 0.0) {
                return None;
            }
            *q = origin + dir * t;
        }
        Some(quad)
    }

    /// The area samples decided for every point of the span of triangle `source` on row `y`
    /// from column `x0` to `x1` (one tile): `(lit, dark)`, bit k for sample k (the first 64),
    /// from the tile's quad, else its quarter's, else its cell's where the span lies in one;
    /// both 0 on a triangle's first span in the tile, or where no quad is found.
    #[must_use]
    #[inline]
    pub fn decisions(
        &self,
        (world, maps, lights): (&WorldBatch, &ShadowMaps, &SceneLights),
        (x0, x1, y): (u32, u32, u32),
        source: u32,
    ) -> (u64, u64) {
        if !self.enabled {
            return (0, 0);
        }
        STATE.with_borrow_mut(|state| {
            let ThreadRegions {
                cache,
                next,
                pending,
            } = state;
            let counts = pending.of(self.pass);
            self.decide_span(
                (world, maps, lights),
                (x0, x1, y),
                source,
                (cache, next, counts),
            )
        })
    }

    /// Adds one span's counts to this thread's for the pass (handed over by [`Self::record`]).
    #[inline]
    pub fn count(&self, c: &ShortcutCounts) {
        STATE.with_borrow_mut(|state| state.pending.of(self.pass).add(c));
    }

    /// [`Self::decisions`], from and into this thread's `cache` (`next` the entry to replace),
    /// quads counted in `counts`.
    #[inline]
    fn decide_span(
        &self,
        (world, maps, lights): (&WorldBatch, &ShadowMaps, &SceneLights),
        (x0, x1, y): (u32, u32, u32),
        source: u32,
        (cache, next, counts): (&mut [Entry; ENTRIES], &mut usize, &mut ShortcutCounts),
    ) -> (u64, u64) {
        let tile = (y / TILE) * self.across + x0 / TILE;
        let found = cache
            .iter_mut()
            .find(|e| e.pass == self.pass && e.tile == tile && e.source == source);
        let Some(entry) = found else {
            cache[*next] = Entry {
                pass: self.pass,
                tile,
                source,
                seen: 1,
                ..Entry::NONE
            };
            *next = (*next + 1) % ENTRIES;
            return (0, 0);
        };
        let mut decide = |side: u32, open: u64| {
            let d = self.decide((world, maps, lights), (x0, y, side), source, open, counts);
            d.unwrap_or_default()
        };
        if !entry.decided {
            entry.seen += 1;
            if entry.seen < 2 {
                return (0, 0);
            }
            entry.decided = true;
            let samples = lights.area.len().min(64);
            let shadowing = lights.area[..samples]
                .iter()
                .enumerate()
                .fold(0u64, |m, (k, l)| m | (u64::from(l.shadows) << k));
            // The samples whose one-sided emitter the triangle lies behind light none of its
            // points (every weight is 0, whatever S_i): no quad needed.
            let behind = behind_samples(world, lights, source, samples);
            entry.whole = decide(TILE, shadowing & !behind);
            entry.whole.lit |= shadowing & behind;
            entry.open = shadowing & !(entry.whole.lit | entry.whole.dark);
        }
        let (mut d, open) = (entry.whole, entry.open);
        // The quarter and the cell, where the span lies in one.
        let (qx, qy) = ((x0 % TILE) / QUARTER, (y % TILE) / QUARTER);
        if open == 0 || qx != (x1 % TILE) / QUARTER {
            return (d.lit, d.dark);
        }
        let q = (qy * 2 + qx) as usize;
        if entry.quarters & (1 << q) == 0 {
            entry.quarters |= 1 << q;
            entry.quarter[q] = decide(QUARTER, open);
        }
        d.lit |= entry.quarter[q].lit;
        d.dark |= entry.quarter[q].dark;
        let open = open & !(d.lit | d.dark);
        let (cx, cy) = ((x0 % TILE) / CELL, (y % TILE) / CELL);
        if open == 0 || cx != (x1 % TILE) / CELL {
            return (d.lit, d.dark);
        }
        let c = (cy * 4 + cx) as usize;
        if entry.cells & (1 << c) == 0 {
            entry.cells |= 1 << c;
            entry.cell[c] = decide(CELL, open);
        }
        (d.lit | entry.cell[c].lit, d.dark | entry.cell[c].dark)
    }

    /// The samples in `open` the quad of the `side`-pixel square holding `(x, y)` decides
    /// for triangle `source` (`None`: no quad), counted in `counts`.
    fn decide(
        &self,
        (world, maps, lights): (&WorldBatch, &ShadowMaps, &SceneLights),
        (x, y, side): (u32, u32, u32),
        source: u32,
        open: u64,
        counts: &mut ShortcutCounts,
    ) -> Option<Decided> {
        // Nothing to decide (every sample unshadowed, or its emitter behind the triangle):
        // no quad.
        if open == 0 {
            return Some(Decided::default());
        }
        let quad = self.square_quad(world, (x, y), side, source)?;
        let first = lights.punctual.len();
        let mut d = Decided::default();
        let mut left = open;
        while left != 0 {
            let k = left.trailing_zeros() as usize;
            left &= left - 1;
            match maps.decided_for_polygon(first + k, &quad, source) {
                Some(1.0) => d.lit |= 1 << k,
                Some(_) => d.dark |= 1 << k,
                None => {}
            }
        }
        counts.quads += 1;
        counts.quad_samples_lit += u64::from(d.lit.count_ones());
        counts.quad_samples_dark += u64::from(d.dark.count_ones());
        Some(d)
    }
}

impl Drop for TileRegions {
    fn drop(&mut self) {
        ShortcutTally::close(self.pass);
    }
}

/// Bit k set where triangle `source` lies wholly behind the plane of area sample k's one-sided
/// emitter (of the first `samples`), by more than 1e-4 radian as seen from the sample, so
/// that the shading points interpolated across it, rounding included, get no light from it.
fn behind_samples(world: &WorldBatch, lights: &SceneLights, source: u32, samples: usize) -> u64 {
    let Some(tri) = world.triangles.get(source as usize) else {
        return 0;
    };
    let corners = tri.map(|i| world.positions[i as usize]);
    lights.area[..samples]
        .iter()
        .enumerate()
        .fold(0u64, |m, (k, l)| {
            let beam = l.frame.z_axis;
            let behind = l.one_sided
                && corners.iter().all(|p| {
                    let d = *p - l.position;
                    d.dot(beam) < -1e-4 * d.length()
                });
            m | (u64::from(behind) << k)
        })
}

#[cfg(test)]
mod tests {
    use glam::{Affine3A, Vec4};

    use super::*;

    /// A 200 x 150 perspective view from `eye` toward the origin (reversed, infinite depth,
    /// as the camera builds it) and a triangle of the plane through `a` with normal `n`.
    fn view_and_world(eye: Vec3, a: Vec3, n: Vec3) -> (View, WorldBatch) {
        let f = (-eye).normalize();
        let r = f.cross(Vec3::Y).normalize();
        let world_from_view =
            Affine3A::from_mat3_translation(Mat3::from_cols(r, r.cross(f), -f), eye);
        let (w, h, f, near) = (200u32, 150u32, 1.5f32, 0.1f32);
        let aspect = w as f32 / h as f32;
        let clip_from_view = Mat4::from_cols(
            Vec4::new(f / aspect, 0.0, 0.0, 0.0),
            Vec4::new(0.0, f, 0.0, 0.0),
            Vec4::new(0.0, 0.0, 0.0, -1.0),
            Vec4::new(0.0, 0.0, near, 0.0),
        );
        let view = View {
            width: w,
            height: h,
            world_from_view,
            clip_from_world: clip_from_view * Mat4::from(world_from_view.inverse()),
            view_from_clip: clip_from_view.inverse(),
            eye,
            forward: world_from_view.transform_vector3(Vec3::NEG_Z).normalize(),
            ..View::default()
        };
        let (u, v) = (
            n.any_orthonormal_vector(),
            n.cross(n.any_orthonormal_vector()),
        );
        let world = WorldBatch {
            positions: vec![a - 50.0 * u - 50.0 * v, a + 50.0 * u, a + 50.0 * v],
            triangles: vec![[0, 1, 2]],
            ..WorldBatch::default()
        };
        (view, world)
    }

    /// The quad of an image tile holds the plane point seen through every position inside
    /// the tile (cast independently, through `clip_from_world`'s inverse), and its corners
    /// fall on the tile's corners widened by a pixel.
    #[test]
    fn a_tiles_quad_holds_what_the_tile_shows_of_the_plane() {
        let mut state = 99u32;
        let mut next = || {
            state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (state >> 8) as f32 / (1u32 << 24) as f32
        };
        let mut checked = 0;
        for case in 0..40 {
            let eye = Vec3::new(4.0 * next() - 2.0, 1.0 + next(), 5.0 + next());
            let n = Vec3::new(next() - 0.5, 1.0, next() - 0.5).normalize();
            let (view, world) = view_and_world(eye, Vec3::new(0.0, -0.5 * next(), 0.0), n);
            let regions = TileRegions::new(&view);
            let world_from_clip = view.clip_from_world.inverse();
            let (x, y) = ((case % 6) * 32 + 5, ((case / 6) % 4) * 32 + 7);
            let Some(quad) = regions.quad(&world, x, y, 0) else {
                continue;
            };
            let (x0, y0) = ((x / TILE * TILE) as f32, (y / TILE * TILE) as f32);
            let (x1, y1) = ((x0 + 32.0).min(200.0), (y0 + 32.0).min(150.0));
            let corners = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)];
            for (q, (cx, cy)) in quad.iter().zip(corners) {
                let c = view.clip_from_world * q.extend(1.0);
                let (sx, sy) = ((c.x / c.w + 1.0) * 100.0, (1.0 - c.y / c.w) * 75.0);
                let (ex, ey) = (
                    cx + (cx - x0 - 16.0).signum(),
                    cy + (cy - y0 - 16.0).signum(),
                );
                assert!(
                    (sx - ex).abs() < 0.01 && (sy - ey).abs() < 0.01,
                    "{sx},{sy}"
                );
            }
            for _ in 0..50 {
                let (px, py) = (x0 + (x1 - x0) * next(), y0 + (y1 - y0) * next());
                let ndc = Vec3::new(px / 100.0 - 1.0, 1.0 - py / 75.0, 0.5);
                let dir = (world_from_clip.project_point3(ndc) - eye).normalize();
                let a = world.positions[0];
                let p = eye + dir * (n.dot(a - eye) / n.dot(dir));
                // Inside: on the same side of every edge, turning the way the quad turns.
                let turn = |i: usize, p: Vec3| {
                    let (q0, q1) = (quad[i], quad[(i + 1) % 4]);
                    (q1 - q0).cross(p - q0).dot(n)
                };
                let sense = turn(0, quad[2]).signum();
                assert!(
                    (0..4).all(|i| turn(i, p) * sense > 0.0),
                    "({px}, {py}) outside the quad"
                );
                checked += 1;
            }
        }
        assert!(checked > 500, "{checked} points checked");
    }
}
