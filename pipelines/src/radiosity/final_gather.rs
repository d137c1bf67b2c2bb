//! The view-dependent final pass (`--set final_gather=on`; Cohen and Wallace 1993, ch. 9.3): the
//! radiosity solution carries only the light after its first bounce, and the display adds the
//! direct light of the emitters and punctual lights per pixel, with ray-cast shadows.
//!
//! Element radiosities smear a shadow edge over an element and their vertex interpolation
//! blurs it further: where light changes fastest (the blocks' contact shadows, the light's
//! penumbrae) the error of the two-pass method is mostly its direct light. Splitting it off:
//!
//! - first pass: each element's directly received radiosity `D_e = rho_e H_e` (H its
//!   irradiance from every light, averaged over the element) becomes the emission the solver
//!   distributes, in place of `E`; the solution is `X' = D + X`, X the indirect light;
//! - display: the vertices carry `(X' - D + E) / pi` (the indirect light, the emitters' own
//!   radiance), and each pixel adds `k_d O_d H(p)` at the pixel's point.
//!
//! H from an emitter, for D and per pixel alike, is its analytic point-to-polygon factor
//! (Lambert; exact at any distance, beside its edge too) times the [`visible_share`] of its
//! stratified samples (each seen one weighted by its `cos cos' / r^2`, through the scene BVH):
//! noise-free wherever an emitter is wholly seen or hidden (a closed room's lit walls),
//! consistent in a penumbra. The punctual lights' H is [`irradiance_at`]'s, the local
//! pipelines' light sources.
//!
//! Nothing is counted twice: D leaves the interpolated part exactly as it entered the solve.

use bevy_ecs::prelude::*;
use foley_engine::accel::SceneBvh;
use foley_engine::batch::WorldBatch;
use foley_engine::lighting::SceneLights;
use foley_engine::lighting::sources::{AreaEmitter, LightSource};
use foley_engine::raster::sampling::{hash64, unit};
use foley_engine::report::RenderCounts;
use glam::Vec3;
use rayon::prelude::*;
use std::collections::BTreeMap;

use super::RadiositySettings;
use super::RadiositySolution;
use super::form_factor::point_to_polygon;
use super::meshing::{Grid, NO_CORNER, PatchMesh, Polygon, triangle_area, triangle_vertex};
use super::punctual::irradiance_at;
use super::recipe::extent;

/// Light samples per pixel over all its image samples (each emitter's; `shadow_samples`'s
/// default), and per sample point of an element: the local pipelines' default `area_samples`.
pub const SAMPLES_PER_PIXEL: u32 = 16;

/// Each element's triangles are sampled on a `POINTS_SIDE` x `POINTS_SIDE` grid of equal-area
/// cells (16 points, each with its own placement of the emitters' samples).
const POINTS_SIDE: usize = 4;

/// The point of triangle `p` at the centre of cell (a, b) of an equal-area grid.
fn cell_point(p: &[Vec3; 3], a: usize, b: usize) -> Vec3 {
    let n = POINTS_SIDE as f32;
    let r = ((a as f32 + 0.5) / n).sqrt();
    let u = (b as f32 + 0.5) / n;
    p[0] * (1.0 - r) + p[1] * (r * (1.0 - u)) + p[2] * (r * u)
}

/// An emitting surface: its unoccluded irradiance is analytic (Lambert's point-to-polygon form
/// factor per triangle, exact and noise-free at any distance, even beside its edge); only its
/// visibility is sampled, by shadow rays towards a stratified pattern of points on it.
struct Emitter {
    /// Its polygons (convex, counter-clockwise from the side that emits), with their unit
    /// normals.
    parts: Vec<(Vec<Vec3>, Vec3)>,
    /// `E = pi L_e`, W/m^2.
    exitance: Vec3,
    /// Where its visibility is sampled from an element's points ([`SAMPLES_PER_PIXEL`]
    /// points a draw).
    pattern: AreaEmitter,
    /// Where it is sampled from a pixel (`shadow_samples` points a draw, over the pixel's
    /// image samples).
    pixel_pattern: AreaEmitter,
}

impl Emitter {
    /// The pattern for a pixel's image samples, or else for an element's points.
    fn pattern(&self, pixel: bool) -> &AreaEmitter {
        if pixel {
            &self.pixel_pattern
        } else {
            &self.pattern
        }
    }

    /// Its form factor from the differential area at `x` (unit normal `n`), unoccluded.
    fn form_factor(&self, x: Vec3, n: Vec3) -> f32 {
        self.parts
            .iter()
            .filter(|(t, m)| (x - t[0]).dot(*m) > 0.0)
            .map(|(t, _)| point_to_polygon(x, n, t))
            .sum()
    }
}

/// The share of an emitter's light that reaches `from` (on a surface of unit normal `n`)
/// past the occluders, estimated on its pattern of equal-area Warn samples: each visible
/// sample weighted by its unoccluded contribution `cos cos' / r^2`, over the sum of those
/// weights. Exactly 1 where the whole emitter is seen and 0 where it is hidden, so the analytic
/// form factor times it is noise-free there; in a penumbra the ratio is consistent (its bias
/// falls as 1 / samples) where the unweighted share of visible samples is not. Samples behind
/// the tangent plane weigh nothing (the analytic factor has clipped that part away).
///
/// An image sample casts rays to one of `stride` interleaved subsets only (`subset`, from the
/// same `pattern`): its seen weight, times `stride`, is taken over the whole pattern's weight,
/// so the pixel's mean over its subsets is the whole pattern's ratio (a ratio per subset would
/// lose the weighting, and at one sample a subset be 0 or 1 again).
fn visible_share(
    from: Vec3,
    n: Vec3,
    pattern: &[LightSource],
    (subset, stride): (&[LightSource], u32),
    visible: &impl Fn(Vec3, Vec3) -> bool,
) -> f32 {
    let weight = |s: &LightSource| {
        let d = s.position - from;
        let r2 = d.length_squared();
        if r2 <= 0.0 {
            return 0.0;
        }
        n.dot(d).max(0.0) * (-s.frame.z_axis.dot(d)).max(0.0) / (r2 * r2)
    };
    let all: f32 = pattern.iter().map(weight).sum();
    // No sample in front of the tangent plane (the caller's factor says part of the emitter
    // is): nothing is known about its visibility; unoccluded is right wherever it is wholly
    // seen, the common case.
    if all <= 0.0 {
        return 1.0;
    }
    let seen: f32 = subset
        .iter()
        .map(|s| (s, weight(s)))
        .filter(|&(s, w)| w > 0.0 && visible(from, s.position))
        .map(|(_, w)| w)
        .sum();
    seen * stride.max(1) as f32 / all
}

/// Subsets of a pattern of `samples` for `spp` image samples: the largest divisor of `spp` up
/// to the pattern's size, so that every subset is taken equally often (each is a fixed part of
/// the emitter: taking some more often would weight those parts more).
fn subsets(spp: u32, samples: u32) -> u32 {
    let spp = spp.max(1);
    (1..=spp.min(samples.max(1)))
        .rev()
        .find(|d| spp.is_multiple_of(*d))
        .unwrap_or(1)
}

/// How a point, or every point of an element, sees the emitters in front of it, from the
/// first pass's own shadow rays: wholly (every ray to every emitter's pattern got through),
/// not at all, or partly. An element seen wholly (or hidden) at all its sample points and
/// corners, and so are its neighbours, has its pixels lit without rays: the share there is
/// exactly 1 (or 0) unless an occluder slips between those points, which the Cornell box's
/// blocks and walls cannot but a thin pole or a slit can: so only with `sight_classes=on`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Sight {
    /// Every emitter in front was wholly seen (vacuously true with none in front).
    pub wholly: bool,
    /// Every emitter in front was wholly hidden (vacuously true with none in front).
    pub hidden: bool,
}

impl Sight {
    /// Nothing known yet: both hold until a share says otherwise.
    pub const UNKNOWN: Self = Self {
        wholly: true,
        hidden: true,
    };

    /// Not known wholly seen nor hidden: cast the rays.
    pub const PARTLY: Self = Self {
        wholly: false,
        hidden: false,
    };

    /// Takes in one emitter's visible share.
    fn add(&mut self, share: f32) {
        self.wholly &= share >= 1.0;
        self.hidden &= share <= 0.0;
    }

    /// Both sights together (an element's from its points').
    #[must_use]
    pub fn and(self, other: Self) -> Self {
        Self {
            wholly: self.wholly && other.wholly,
            hidden: self.hidden && other.hidden,
        }
    }

    /// The display's attribute: 1 wholly seen, -1 hidden, 0 partly (wholly wins when no
    /// emitter is in front: the per-pixel factor is still evaluated, and is 0 there).
    #[must_use]
    pub fn class(self) -> f32 {
        if self.wholly {
            1.0
        } else if self.hidden {
            -1.0
        } else {
            0.0
        }
    }

    /// From an interpolated [`Sight::class`]: only a pixel whose three vertices agree (the
    /// interpolation of a constant is that constant up to rounding) is wholly seen or hidden.
    #[must_use]
    pub fn of_class(class: f32) -> Self {
        Self {
            wholly: class > 1.0 - 1e-5,
            hidden: class < -1.0 + 1e-5,
        }
    }
}

/// Scratch of the emitters' sample patterns: each emitter's whole pattern, kept while one
/// pixel's image samples are shaded (its placement is the pixel's, so it is the same for all
/// of them: built once a pixel, not once a sample), and one subset of it.
#[derive(Default)]
struct Patterns {
    /// The pixel the whole patterns were placed for, and the [`FinalGather::generation`] they
    /// came from (`None`: rebuilt at every call).
    pixel: Option<(u32, u32, u64)>,
    /// Per emitter, its whole pattern (empty: not built yet).
    whole: Vec<Vec<LightSource>>,
    /// The samples of one subset.
    part: Vec<LightSource>,
}

impl Patterns {
    /// Keeps the whole patterns if they were placed for `pixel`, else drops them.
    fn keep_for(&mut self, pixel: Option<(u32, u32, u64)>) {
        if pixel.is_none() || self.pixel != pixel {
            self.whole.iter_mut().for_each(Vec::clear);
            self.pixel = pixel;
        }
    }
}

/// The final pass's state, rebuilt with the first pass.
#[derive(Resource, Default)]
pub struct FinalGather {
    /// The shadow test: the world's triangles.
    bvh: Option<SceneBvh>,
    /// The punctual lights.
    punctual: Vec<LightSource>,
    /// The emitters.
    emitters: Vec<Emitter>,
    /// Each world triangle's front normal (its polygon's).
    triangle_normal: Vec<Vec3>,
    /// `D_e = rho_e H_e` per element.
    pub element_direct: Vec<Vec3>,
    /// `E_e` per element (the emitters' own radiosity).
    pub element_emission: Vec<Vec3>,
    /// Per display vertex, how the elements around it see the emitters ([`Sight::class`]):
    /// the display interpolates it, and a pixel whose three vertices agree casts no rays.
    pub vertex_sight: Vec<f32>,
    /// Per element, how it sees the emitters (the vertex classes are made from these).
    pub element_sight: Vec<Sight>,
    /// Shadow rays per pixel per emitter (`shadow_samples`).
    pixel_samples: u32,
    /// Which first pass built the emitters (a process-wide count): the display threads' cached
    /// patterns are never another run's.
    generation: u64,
    /// Shadow-ray lift and the distance to aim directional lights at, metres.
    offset: f32,
    far: f32,
}

/// Run condition: the final pass is on.
pub fn final_gather_on(settings: Res<RadiositySettings>) -> bool {
    settings.final_gather
}

/// The lights of the display's pixels: a pixel's image samples take interleaved subsets of
/// one stratified pattern of [`SAMPLES_PER_PIXEL`] samples per emitter (placed per pixel), so
/// together they see the whole pattern, for the rays of one sample each.
pub struct PixelLights<'a> {
    gather: &'a FinalGather,
    /// Subsets per pattern: the image samples per pixel, at most the pattern's size.
    stride: u32,
}

impl PixelLights<'_> {
    /// The irradiance H at image sample `k` of pixel `pixel` (x, y), at point `p` on world
    /// triangle `source`, whose side facing `to_eye` is lit; the radiance is `k_d O_d H`, the
    /// local pipelines' Lambert term.
    #[must_use]
    pub fn irradiance(
        &self,
        p: Vec3,
        source: u32,
        to_eye: Vec3,
        pixel: (u32, u32),
        k: u32,
        sight: Sight,
    ) -> Vec3 {
        thread_local! {
            static PATTERNS: std::cell::RefCell<Patterns> =
                std::cell::RefCell::new(Patterns::default());
        }
        let g = self.gather;
        let Some(n) = g.triangle_normal.get(source as usize) else {
            return Vec3::ZERO;
        };
        let n = if n.dot(to_eye) < 0.0 { -*n } else { *n };
        let h = hash64((u64::from(pixel.1) << 32) | u64::from(pixel.0));
        let rotation = (unit(h), unit(hash64(h ^ 0x5bd1_e995)));
        PATTERNS.with_borrow_mut(|patterns| {
            patterns.keep_for(Some((pixel.0, pixel.1, g.generation)));
            g.irradiance(
                p,
                n,
                rotation,
                (k % self.stride, self.stride),
                (patterns, true),
                sight,
            )
            .0
        })
    }
}

impl FinalGather {
    /// The irradiance at `p` (unit normal `n`, on the lit side): the punctual lights'
    /// (`irradiance_at`, the local pipelines' light sources), and each emitter's `E F V`, F
    /// analytic and V its [`visible_share`] on the samples `subset` of its pattern (placed by
    /// `rotation`): noise-free wherever an emitter is wholly seen or hidden, even beside its
    /// edge (a closed room's walls), consistent in penumbrae. Where the point is `known` to
    /// see every emitter wholly (or none), V is 1 (or 0) without rays; the returned [`Sight`]
    /// is what this point's shares were. `pixel`: the pixels' patterns, else the elements'.
    fn irradiance(
        &self,
        p: Vec3,
        n: Vec3,
        rotation: (f32, f32),
        subset: (u32, u32),
        (patterns, pixel): (&mut Patterns, bool),
        known: Sight,
    ) -> (Vec3, Sight) {
        let mut sight = Sight::UNKNOWN;
        let Some(bvh) = &self.bvh else {
            return (Vec3::ZERO, sight);
        };
        let visible = |a: Vec3, b: Vec3| bvh.visible(a, b);
        let mut h = irradiance_at(p, n, self.punctual.iter(), self.offset, self.far, &visible);
        if known.hidden && !known.wholly {
            return (h, known);
        }
        let from = p + n * self.offset;
        let Patterns { whole, part, .. } = patterns;
        if whole.len() < self.emitters.len() {
            whole.resize_with(self.emitters.len(), Vec::new);
        }
        for (emitter, pattern) in self.emitters.iter().zip(whole.iter_mut()) {
            let f = emitter.form_factor(p, n);
            if f <= 0.0 {
                continue;
            }
            let share = if known.wholly {
                1.0
            } else {
                let source = emitter.pattern(pixel);
                let count = if pixel {
                    self.pixel_samples
                } else {
                    SAMPLES_PER_PIXEL
                } as usize;
                if pattern.is_empty() {
                    source.sample_subset_into(rotation, (0, 1), pattern);
                }
                let (first, stride) = subset;
                let sides = pattern.len() / count;
                if stride <= 1 {
                    visible_share(from, n, pattern, (pattern, 1), &visible)
                } else {
                    part.clear();
                    if sides > 0 && pattern.len() == sides * count {
                        // Subset `first` is the pattern's samples first, first + stride, ...
                        // (`sample_subset_into`'s; visible_share reads only their places).
                        part.extend(
                            pattern
                                .chunks(sides)
                                .skip(first as usize)
                                .step_by(stride as usize)
                                .flatten(),
                        );
                    } else {
                        source.sample_subset_into(rotation, subset, part);
                    }
                    visible_share(from, n, pattern, (part, stride), &visible)
                }
            };
            sight.add(share);
            h += emitter.exitance * (f * share);
        }
        (h, sight)
    }

    /// The lights for a display at `spp` samples per pixel; `None` before the first pass.
    #[must_use]
    pub fn pixel_lights(&self, spp: u32) -> Option<PixelLights<'_>> {
        self.bvh.as_ref()?;
        Some(PixelLights {
            gather: self,
            stride: subsets(spp, self.pixel_samples),
        })
    }
}

/// `D_e = rho_e H_e`, H averaged over the element's triangles (area-weighted; [`cell_point`]),
/// and per display vertex the [`Sight`] class of the elements around it: each element's from
/// its sample points and its corners. Also each element's own [`Sight`].
fn element_direct(
    gather: &FinalGather,
    mesh: &PatchMesh,
    reflectance: &[Vec3],
) -> (Vec<Vec3>, Vec<Sight>, Vec<f32>) {
    let all: Vec<u32> = (0..mesh.element_count() as u32).collect();
    let (direct, sight) = direct_of(gather, mesh, reflectance, &all);
    let classes = vertex_classes(mesh, &sight);
    (direct, sight, classes)
}

/// `D_e` and the [`Sight`] of each of `elements` (indices into `mesh`, in order), from their
/// display triangles' sample points and their corners: what a split element's pieces need.
pub(super) fn direct_of(
    gather: &FinalGather,
    mesh: &PatchMesh,
    reflectance: &[Vec3],
    elements: &[u32],
) -> (Vec<Vec3>, Vec<Sight>) {
    let mut slot = vec![u32::MAX; mesh.element_count()];
    for (k, &e) in elements.iter().enumerate() {
        slot[e as usize] = k as u32;
    }
    let triangles: Vec<usize> = (0..mesh.triangles.len())
        .filter(|&t| slot[mesh.triangle_element[t] as usize] != u32::MAX)
        .collect();
    let per_triangle: Vec<(u32, f32, Vec3, Sight)> = triangles
        .par_iter()
        .map_init(Patterns::default, |patterns, &t| {
            let (tri, e) = (mesh.triangles[t], mesh.triangle_element[t]);
            let p = tri.map(|i| mesh.positions[i as usize]);
            let a = triangle_area(p[0], p[1], p[2]);
            let n = mesh.element_normal(e as usize);
            let mut h = Vec3::ZERO;
            let mut sight = Sight::UNKNOWN;
            for k in 0..POINTS_SIDE * POINTS_SIDE {
                let x = cell_point(&p, k / POINTS_SIDE, k % POINTS_SIDE);
                let seed = hash64(((t as u64) << 8) | k as u64);
                let rotation = (unit(seed), unit(hash64(seed ^ 0x5bd1_e995)));
                patterns.keep_for(None);
                let (hx, s) =
                    gather.irradiance(x, n, rotation, (0, 1), (patterns, false), Sight::PARTLY);
                h += hx;
                sight = sight.and(s);
            }
            (
                slot[e as usize],
                a,
                h / (POINTS_SIDE * POINTS_SIDE) as f32,
                sight,
            )
        })
        .collect();
    // The corners too: a shadow's edge may pass between an element's sample points and its
    // boundary.
    let mut corners: Vec<u32> = elements
        .iter()
        .flat_map(|&e| mesh.element_corners[e as usize])
        .filter(|&v| v != NO_CORNER)
        .collect();
    corners.sort_unstable();
    corners.dedup();
    let corner_sight: Vec<Sight> = corners
        .par_iter()
        .map_init(Patterns::default, |patterns, &v| {
            let x = mesh.positions[v as usize];
            let n = mesh.polygons[mesh.vertex_polygon[v as usize] as usize].normal;
            let seed = hash64(u64::from(v) ^ 0x9e37_79b9_7f4a_7c15);
            let rotation = (unit(seed), unit(hash64(seed ^ 0x5bd1_e995)));
            patterns.keep_for(None);
            gather
                .irradiance(x, n, rotation, (0, 1), (patterns, false), Sight::PARTLY)
                .1
        })
        .collect();
    let count = elements.len();
    let mut sum = vec![Vec3::ZERO; count];
    let mut weight = vec![0.0f32; count];
    let mut sight = vec![Sight::UNKNOWN; count];
    for (k, a, h, s) in per_triangle {
        sum[k as usize] += a * h;
        weight[k as usize] += a;
        sight[k as usize] = sight[k as usize].and(s);
    }
    for (s, &e) in sight.iter_mut().zip(elements) {
        for &v in mesh.element_corners[e as usize]
            .iter()
            .filter(|&&v| v != NO_CORNER)
        {
            let at = corners.binary_search(&v).expect("a listed corner");
            *s = s.and(corner_sight[at]);
        }
    }
    let direct = sum
        .iter()
        .zip(&weight)
        .zip(elements)
        .map(|((s, &w), &e)| {
            if w > 0.0 {
                reflectance[e as usize] * (*s / w)
            } else {
                Vec3::ZERO
            }
        })
        .collect();
    (direct, sight)
}

/// Per display vertex, the [`Sight::class`] of the elements around it (every element having it
/// as a corner).
pub(super) fn vertex_classes(mesh: &PatchMesh, element_sight: &[Sight]) -> Vec<f32> {
    let mut around = vec![Sight::UNKNOWN; mesh.positions.len()];
    for (s, corners) in element_sight.iter().zip(&mesh.element_corners) {
        for &v in corners.iter().filter(|&&v| v != NO_CORNER) {
            around[v as usize] = around[v as usize].and(*s);
        }
    }
    around.into_iter().map(Sight::class).collect()
}

/// The corners of a polygon of the mesh, counter-clockwise about its normal.
fn outline(mesh: &PatchMesh, polygon: &Polygon) -> Vec<Vec3> {
    let at = |v: u32| mesh.positions[(polygon.first_vertex + v) as usize];
    match polygon.grid {
        Grid::Quad { nu, nv, .. } => [(0, 0), (nu, 0), (nu, nv), (0, nv)]
            .map(|(i, j)| at(j * (nu + 1) + i))
            .to_vec(),
        Grid::Triangle { n, .. } => [(0, 0), (n, 0), (0, n)]
            .map(|(i, j)| at(triangle_vertex(n, i, j)))
            .to_vec(),
    }
}

/// The emitting elements, one emitter per object and exitance: the emitting display
/// triangles (counter-clockwise from the side that emits) for its samples, and for its
/// analytic factor the outlines of the polygons wholly in it (a lamp's one quad, not its
/// elements' triangles: the factor is evaluated per image sample).
fn emitters_of(mesh: &PatchMesh, emission: &[Vec3], pixel_samples: u32) -> Vec<Emitter> {
    // One emitter per object and exitance: two lamps of one object keep their own colours.
    type Key = (u32, [u32; 3]);
    type Parts = (Vec<[Vec3; 3]>, Vec3, f32, BTreeMap<u32, Vec<[Vec3; 3]>>);
    let polygon_of = |tri: &[u32; 3]| mesh.vertex_polygon[tri[0] as usize];
    let mut triangles_of = vec![0usize; mesh.polygons.len()];
    for tri in &mesh.triangles {
        triangles_of[polygon_of(tri) as usize] += 1;
    }
    let mut by_object: BTreeMap<Key, Parts> = BTreeMap::new();
    for (tri, &e) in mesh.triangles.iter().zip(&mesh.triangle_element) {
        let e = e as usize;
        if emission[e].max_element() <= 0.0 {
            continue;
        }
        let object = mesh.patch_object(mesh.element_patch[e] as usize);
        let p = tri.map(|i| mesh.positions[i as usize]);
        let a = triangle_area(p[0], p[1], p[2]);
        let key = (object, emission[e].to_array().map(f32::to_bits));
        let entry = by_object.entry(key).or_default();
        entry.0.push(p);
        entry.1 += a * emission[e];
        entry.2 += a;
        entry.3.entry(polygon_of(tri)).or_default().push(p);
    }
    by_object
        .into_values()
        .filter(|(_, _, area, _)| *area > 0.0)
        .map(|(triangles, power, area, polygons)| {
            let exitance = power / area;
            let pattern_of = |samples| {
                AreaEmitter::new(
                    triangles.clone(),
                    exitance * std::f32::consts::FRAC_1_PI,
                    (false, false),
                    true,
                    samples,
                    None,
                )
            };
            let (pattern, pixel_pattern) =
                (pattern_of(SAMPLES_PER_PIXEL), pattern_of(pixel_samples));
            let mut parts = Vec::new();
            for (polygon, tris) in polygons {
                let whole = &mesh.polygons[polygon as usize];
                if tris.len() == triangles_of[polygon as usize] {
                    parts.push((outline(mesh, whole), whole.normal));
                } else {
                    parts.extend(tris.into_iter().map(|t| {
                        let n = (t[1] - t[0]).cross(t[2] - t[0]).normalize_or_zero();
                        (t.to_vec(), n)
                    }));
                }
            }
            Emitter {
                parts,
                exitance,
                pattern,
                pixel_pattern,
            }
        })
        .collect()
}

/// First pass, in place of shooting the punctual lights: each element's directly received
/// radiosity `D_e` from every light (emitters and punctual lights) becomes the emission to
/// distribute, and `E` is kept aside for the display. Reports `final_gather_direct_microseconds`.
pub fn gather_direct_light(
    settings: Res<RadiositySettings>,
    world: Res<WorldBatch>,
    lights: Res<SceneLights>,
    mut solution: ResMut<RadiositySolution>,
    mut gather: ResMut<FinalGather>,
    mut counts: ResMut<RenderCounts>,
) {
    let s = &mut *solution;
    if s.stale {
        let start = std::time::Instant::now();
        let size = extent(&s.mesh);
        let g = &mut *gather;
        g.bvh = Some(SceneBvh::build(&world));
        g.punctual = lights.punctual.clone();
        g.pixel_samples = settings.shadow_samples;
        g.emitters = emitters_of(&s.mesh, &s.element_emission, g.pixel_samples);
        static GENERATION: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);
        g.generation = GENERATION.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        g.offset = 1e-4 * size;
        g.far = 1e3 * size;
        g.triangle_normal = vec![Vec3::ZERO; world.triangles.len()];
        for polygon in &s.mesh.polygons {
            // A double-sided surface's two copies share the triangle; the display turns the
            // normal to the side seen.
            if let Some(n) = g.triangle_normal.get_mut(polygon.source as usize) {
                *n = polygon.normal;
            }
        }
        let (direct, element_sight, sight) = element_direct(g, &s.mesh, &s.element_reflectance);
        g.vertex_sight = sight;
        g.element_sight = element_sight;
        g.element_emission = std::mem::replace(&mut s.element_emission, direct.clone());
        g.element_direct = direct;
        s.seconds.lights = start.elapsed().as_secs_f64();
    }
    counts.set(
        "final_gather_direct_microseconds",
        (s.seconds.lights * 1e6) as u64,
    );
}

/// `(x - d).max(0) + e` per entry: what the solve's `x` holds beyond the direct light `d`,
/// with the emission `e` put back.
pub(super) fn indirect_and_emitted(x: &[Vec3], d: &[Vec3], e: &[Vec3]) -> Vec<Vec3> {
    x.iter()
        .zip(d)
        .zip(e)
        .map(|((x, d), e)| (*x - *d).max(Vec3::ZERO) + *e)
        .collect()
}

/// First pass, after the solve: the display's vertex radiances become `(X' - D + E) / pi`
/// (the indirect light and the emitters' own), and the element and patch radiosities the
/// whole `B = E + X'` (progressive refinement's previews, drawn during the solve, show `X'`).
pub fn separate_direct_light(gather: Res<FinalGather>, mut solution: ResMut<RadiositySolution>) {
    let s = &mut *solution;
    if !s.stale || gather.element_direct.len() != s.element_radiosity.len() {
        return;
    }
    let shown = indirect_and_emitted(
        &s.element_radiosity,
        &gather.element_direct,
        &gather.element_emission,
    );
    s.vertex_radiance = super::recipe::radiance_at_vertices(s, &shown);
    for (b, e) in s.element_radiosity.iter_mut().zip(&gather.element_emission) {
        *b += *e;
    }
    // The published patches carry the whole B = E + X' and their own emission (plus the
    // ambient light they reflect, as without the final pass), not the solve's D.
    let emitted = super::recipe::patch_emission(&s.mesh, &gather.element_emission);
    let direct = super::recipe::patch_emission(&s.mesh, &gather.element_direct);
    s.patch_emission = indirect_and_emitted(&s.patch_emission, &direct, &emitted);
    if let Some(sol) = &mut s.solution {
        for (b, e) in sol.radiosity.iter_mut().zip(&emitted) {
            *b += *e;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 2 x 2 m square at height 0.5 over the origin, facing down, as `n` equal-area samples.
    fn square_overhead(n: u32) -> Vec<LightSource> {
        let mut samples = Vec::new();
        square_emitter(n).samples_into((0.5, 0.5), &mut samples);
        samples
    }

    /// The emitter of [`square_overhead`].
    fn square_emitter(n: u32) -> AreaEmitter {
        let [a, b, c, d] =
            [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)].map(|(x, z)| Vec3::new(x, 0.5, z));
        AreaEmitter::new(
            vec![[a, b, c], [a, c, d]],
            Vec3::ONE,
            (false, false),
            true,
            n,
            None,
        )
    }

    #[test]
    fn the_subsets_shares_average_to_the_whole_patterns() {
        // A pixel's image samples each cast rays to one subset: their mean must be the whole
        // pattern's weighted share, for any number of subsets, with only a strip seen.
        let emitter = square_emitter(16);
        let seen = |_: Vec3, b: Vec3| b.x.abs() < 0.5;
        let (from, n) = (Vec3::new(0.3, 0.0, -0.2), Vec3::Y);
        let rotation = (0.37, 0.61);
        let mut pattern = Vec::new();
        emitter.sample_subset_into(rotation, (0, 1), &mut pattern);
        let whole = visible_share(from, n, &pattern, (&pattern, 1), &seen);
        assert!(whole > 0.1 && whole < 0.9, "whole-pattern share {whole}");
        for stride in [2u32, 4, 8, 16] {
            let mut sum = 0.0;
            for first in 0..stride {
                let mut part = Vec::new();
                emitter.sample_subset_into(rotation, (first, stride), &mut part);
                sum += visible_share(from, n, &pattern, (&part, stride), &seen);
            }
            let mean = sum / stride as f32;
            assert!(
                (mean - whole).abs() < 1e-5,
                "{stride} subsets: mean share {mean}, whole pattern {whole}"
            );
        }
    }

    #[test]
    fn the_share_seen_is_exact_where_the_emitter_is_wholly_seen_or_hidden() {
        let samples = square_overhead(16);
        assert_eq!(samples.len(), 16);
        assert_eq!(
            visible_share(Vec3::ZERO, Vec3::Y, &samples, (&samples, 1), &|_, _| true),
            1.0
        );
        assert_eq!(
            visible_share(Vec3::ZERO, Vec3::Y, &samples, (&samples, 1), &|_, _| false),
            0.0
        );
        // Every sample behind the tangent plane: nothing known, taken as seen (the caller's
        // analytic factor is what weighs).
        assert_eq!(
            visible_share(Vec3::ZERO, -Vec3::Y, &samples, (&samples, 1), &|_, _| false),
            1.0
        );
    }

    #[test]
    fn the_share_seen_is_the_ratio_of_the_form_factors_not_of_the_areas() {
        // Only the strip |x| < 0.5 is seen: the light that arrives is the strip's form factor
        // over the square's (Lambert's closed form), not the strip's half of the area.
        let samples = square_overhead(1024);
        let strip =
            [(-0.5, -1.0), (0.5, -1.0), (0.5, 1.0), (-0.5, 1.0)].map(|(x, z)| Vec3::new(x, 0.5, z));
        let square =
            [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)].map(|(x, z)| Vec3::new(x, 0.5, z));
        let want = point_to_polygon(Vec3::ZERO, Vec3::Y, &strip)
            / point_to_polygon(Vec3::ZERO, Vec3::Y, &square);
        let got = visible_share(
            Vec3::ZERO,
            Vec3::Y,
            &samples,
            (&samples, 1),
            &|_, b: Vec3| b.x.abs() < 0.5,
        );
        assert!(
            (got - want).abs() < 0.01 * want,
            "share {got}, closed form {want}"
        );
        assert!(
            want > 0.6,
            "the test must tell it from the area share 0.5: {want}"
        );
    }

    #[test]
    fn every_subset_is_taken_equally_often() {
        for (spp, want) in [
            (0, 1),
            (1, 1),
            (4, 4),
            (9, 9),
            (16, 16),
            (17, 1),
            (25, 5),
            (32, 16),
            (64, 16),
        ] {
            let d = subsets(spp, SAMPLES_PER_PIXEL);
            assert_eq!(d, want, "spp {spp}");
            assert!(spp.max(1).is_multiple_of(d), "spp {spp}: {d} subsets");
        }
    }
}
