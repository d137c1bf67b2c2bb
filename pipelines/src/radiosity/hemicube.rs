//! The hemicube (Cohen and Greenberg 1985; FvDFH 16.13.2): the scene is z-buffered onto the
//! five faces of a half cube over a receiving point, recording patch ids instead of colours,
//! and each cell adds its precomputed delta form factor to the form factor of the patch it
//! shows.
//!
//! The faces go through the project's rasterizer pieces: homogeneous clipping
//! (`clip_triangle_positions`, the same Sutherland-Hodgman the views use) and the fixed-point
//! top-left triangle setup (`EdgeSetup`), so patches that share an edge cover every cell once.
//! Only the fill is specialised: a depth and an id per cell, no attributes, no shading.
//! Each hemicube draws only what its faces can show: the scene's hierarchy is walked against
//! the faces' view volumes first ([`super::hemicube_cull`]), so its cost follows the triangles
//! in view, not the scene's.

use foley_engine::batch::unit_normal;
use foley_engine::raster::clip::clip_triangle_positions;
use foley_engine::raster::{EdgeSetup, SUBPIXEL_BITS, ScreenVertex, outcode};
use glam::{Vec3, Vec4};

use rayon::prelude::*;

use super::hemicube_cull::{FaceVolumes, Reach, TriangleBvh, spans_a_centre};
use super::matrix::FormFactorMatrix;
use super::meshing::PatchMesh;

/// A cell's key showing nothing (odd, as a back's: it sends nothing).
const NONE: u32 = u32::MAX;

/// Delta form factors of a hemicube of `resolution` cells across the top face, normalised so
/// that all five faces sum to exactly 1 (in f64; the f32 table to within rounding).
#[derive(Clone, Debug, PartialEq)]
pub struct DeltaFormFactors {
    /// Cells across the top face (even).
    pub resolution: u32,
    /// Top face, `resolution^2`, row-major: `dA / (pi (x^2 + y^2 + 1)^2)`.
    pub top: Vec<f32>,
    /// One side face, `resolution x resolution / 2` (row 0 at the top edge, z = 1):
    /// `z dA / (pi (x^2 + z^2 + 1)^2)`.
    pub side: Vec<f32>,
}

impl DeltaFormFactors {
    /// The table for `resolution` (even, >= 2).
    #[must_use]
    pub fn new(resolution: u32) -> Self {
        let r = resolution.max(2) & !1;
        let (top, side) = raw_delta_form_factors(r);
        // Normalise: the discrete cells miss the exact integral by O(1/r^2).
        let total: f64 = top.iter().sum::<f64>() + 4.0 * side.iter().sum::<f64>();
        Self {
            resolution: r,
            top: top.iter().map(|d| (d / total) as f32).collect(),
            side: side.iter().map(|d| (d / total) as f32).collect(),
        }
    }

    /// The sum over the five faces (1 to within f32 rounding).
    #[must_use]
    pub fn sum(&self) -> f64 {
        self.top.iter().map(|&d| f64::from(d)).sum::<f64>()
            + 4.0 * self.side.iter().map(|&d| f64::from(d)).sum::<f64>()
    }
}

/// The delta form factors of a hemicube of `r` cells across the top face (even), before
/// normalisation, in f64 and laid out as [`DeltaFormFactors`]: each cell's form factor
/// evaluated at its centre times its area (the midpoint rule), so their sum approaches the
/// exact 1 with an error of O(1/r^2).
fn raw_delta_form_factors(r: u32) -> (Vec<f64>, Vec<f64>) {
    let cell = 2.0 / f64::from(r);
    let da = cell * cell;
    let pi = std::f64::consts::PI;
    let at = |k: u32| -1.0 + (f64::from(k) + 0.5) * cell;
    let mut top = Vec::with_capacity((r * r) as usize);
    for j in 0..r {
        for i in 0..r {
            let (x, y) = (at(i), at(j));
            top.push(da / (pi * (x * x + y * y + 1.0).powi(2)));
        }
    }
    let mut side = Vec::with_capacity((r * r / 2) as usize);
    for j in 0..r / 2 {
        let z = 1.0 - (f64::from(j) + 0.5) * cell;
        for i in 0..r {
            let x = at(i);
            side.push(z * da / (pi * (x * x + z * z + 1.0).powi(2)));
        }
    }
    (top, side)
}

/// What the hemicube renders: the display triangles of a [`PatchMesh`], each with its patch
/// and unit front normal, and the hierarchy over them that culls each hemicube's triangles.
#[derive(Clone, Debug)]
pub struct HemicubeScene<'a> {
    /// Vertex positions.
    pub positions: &'a [Vec3],
    /// Triangles (counter-clockwise from the front).
    pub triangles: &'a [[u32; 3]],
    /// Patch of each triangle (the shooting or receiving patch's own are not drawn).
    pub triangle_patch: Vec<u32>,
    /// The id a cell showing the triangle records: its patch ([`Self::new`]) or its element
    /// ([`Self::to_elements`], progressive refinement's shots to the elements).
    pub triangle_id: Vec<u32>,
    /// Unit front normal of each triangle.
    pub triangle_normal: Vec<Vec3>,
    /// Whether the triangle's surface is double-sided: its back is the front of its twin (the
    /// other side's copy, at the same place), so it is not drawn from behind at all.
    pub triangle_double_sided: Vec<bool>,
    /// Number of ids (patches or elements: the length of a row).
    pub patches: usize,
    /// Near plane distance (metres): a small fraction of the scene.
    pub near: f32,
    /// The bounding-volume hierarchy over the triangles, built once and shared by every
    /// hemicube (and every worker).
    pub cull: TriangleBvh,
    /// The triangles in the hierarchy's leaf order, each with what the hemicube reads of it,
    /// so a leaf's are together in memory.
    leaf_triangles: Vec<LeafTriangle>,
}

/// A triangle as the culled hemicube reads it.
#[derive(Clone, Copy, Debug)]
struct LeafTriangle {
    corners: [Vec3; 3],
    normal: Vec3,
    /// Its index in the scene (the cells' keys).
    index: u32,
    patch: u32,
    double_sided: bool,
}

impl<'a> HemicubeScene<'a> {
    /// The scene of `mesh`, with a near plane at `near` metres.
    #[must_use]
    pub fn new(mesh: &'a PatchMesh, near: f32) -> Self {
        // Keys hold a triangle index shifted left by one.
        debug_assert!(mesh.triangles.len() < 1 << 31);
        let triangle_patch: Vec<u32> = mesh
            .triangle_element
            .iter()
            .map(|&e| mesh.element_patch[e as usize])
            .collect();
        let triangle_normal = mesh
            .triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| mesh.positions[i as usize]);
                unit_normal((b - a).cross(c - a))
            })
            .collect();
        let triangle_double_sided = mesh
            .triangle_element
            .iter()
            .map(|&e| {
                let patch = mesh.element_patch[e as usize] as usize;
                mesh.polygons[mesh.patch_polygon[patch] as usize].double_sided
            })
            .collect();
        let triangle_normal: Vec<Vec3> = triangle_normal;
        let triangle_double_sided: Vec<bool> = triangle_double_sided;
        let cull = TriangleBvh::new(&mesh.positions, &mesh.triangles);
        let leaf_triangles = cull
            .order()
            .iter()
            .map(|&k| {
                let i = k as usize;
                LeafTriangle {
                    corners: mesh.triangles[i].map(|v| mesh.positions[v as usize]),
                    normal: triangle_normal[i],
                    index: k,
                    patch: triangle_patch[i],
                    double_sided: triangle_double_sided[i],
                }
            })
            .collect();
        Self {
            positions: &mesh.positions,
            triangles: &mesh.triangles,
            triangle_id: triangle_patch.clone(),
            triangle_patch,
            triangle_normal,
            triangle_double_sided,
            patches: mesh.patch_count(),
            near,
            cull,
            leaf_triangles,
        }
    }

    /// As [`Self::new`], but the cells record elements: a hemicube over a shooting patch gives
    /// the form factors `F_pe` from the patch to every element (Cohen et al. 1988).
    #[must_use]
    pub fn to_elements(mesh: &'a PatchMesh, near: f32) -> Self {
        Self {
            triangle_id: mesh.triangle_element.clone(),
            patches: mesh.element_count(),
            ..Self::new(mesh, near)
        }
    }
}

/// Whether a triangle at `l` in the hemicube's frame over `centre` (first corner `p0`, front
/// `normal`) is drawn: 0 not at all (wholly at or below the near plane, or the back of a
/// double-sided surface), 1 from the front, 2 from the back (it hides, sends nothing).
#[inline]
fn facing(l: [Vec3; 3], near: f32, centre: Vec3, p0: Vec3, normal: Vec3, double_sided: bool) -> u8 {
    // Wholly in or below the tangent plane: outside the hemicube.
    if l[0].z <= near && l[1].z <= near && l[2].z <= near {
        return 0;
    }
    if normal.dot(centre - p0) > 0.0 {
        1
    } else if double_sided {
        // Its twin, facing this way, shows (and hides) the same place.
        0
    } else {
        2
    }
}

/// Per-worker buffers, reused from one hemicube to the next.
#[derive(Clone, Debug, Default)]
pub struct HemicubeScratch {
    /// Triangles the last hemicube transformed.
    transformed: usize,
    /// The five faces' cells one after another (top, then the sides in [`FACES`] order):
    /// the nearest depth so far, and the key of the triangle showing (`k << 1`, plus 1 for a
    /// back; [`NONE`] for nothing).
    depth: Vec<f32>,
    keys: Vec<u32>,
    /// [`hemicube_row_unculled`]'s vertices in the hemicube's frame, per-face vertices and
    /// outcodes, and per-triangle facing.
    local: Vec<Vec3>,
    clip: Vec<Vec4>,
    codes: Vec<u8>,
    side: Vec<u8>,
}

impl HemicubeScratch {
    /// Triangles the last hemicube transformed into its frame: those its faces may show
    /// (every one, unculled).
    #[must_use]
    pub fn transformed(&self) -> usize {
        self.transformed
    }

    /// Starts a hemicube of resolution `r`: empty faces.
    fn begin(&mut self, r: u32) {
        let cells = face_offset(5, r);
        self.depth.clear();
        self.depth.resize(cells, f32::NEG_INFINITY);
        self.keys.clear();
        self.keys.resize(cells, NONE);
        self.transformed = 0;
    }
}

/// The five faces: which local axis is the view direction, which are x and up, with signs.
/// Local frame: (t, b, n), n the receiving normal.
#[derive(Clone, Copy)]
enum Face {
    Top,
    Side {
        depth: usize,
        depth_sign: f32,
        x: usize,
        x_sign: f32,
    },
}

impl Face {
    /// Cells across and down the face.
    #[inline]
    fn size(self, r: u32) -> (u32, u32) {
        match self {
            Face::Top => (r, r),
            Face::Side { .. } => (r, r / 2),
        }
    }

    /// Viewing transform of `l` (the hemicube's frame) into the face's clip space: a 90
    /// degree frustum, reversed depth z/w = near / distance; a side face keeps only its upper
    /// half (y' = 2y - w).
    #[inline]
    fn clip(self, l: Vec3, near: f32) -> Vec4 {
        match self {
            Face::Top => Vec4::new(l.x, l.y, near, l.z),
            Face::Side {
                depth,
                depth_sign,
                x,
                x_sign,
            } => {
                let d = depth_sign * l[depth];
                Vec4::new(x_sign * l[x], 2.0 * l.z - d, near, d)
            }
        }
    }
}

/// The faces in the order of the delta form factors' sums and of [`Reach::faces`]' bits.
const FACES: [Face; 5] = [
    Face::Top,
    Face::Side {
        depth: 0,
        depth_sign: 1.0,
        x: 1,
        x_sign: 1.0,
    },
    Face::Side {
        depth: 0,
        depth_sign: -1.0,
        x: 1,
        x_sign: -1.0,
    },
    Face::Side {
        depth: 1,
        depth_sign: 1.0,
        x: 0,
        x_sign: -1.0,
    },
    Face::Side {
        depth: 1,
        depth_sign: -1.0,
        x: 0,
        x_sign: 1.0,
    },
];

/// First cell of face `f` in [`HemicubeScratch`]'s buffers (`f = 5`: their length).
#[inline]
fn face_offset(f: usize, r: u32) -> usize {
    let r = r as usize;
    if f == 0 {
        0
    } else {
        r * r + (f - 1) * r * r / 2
    }
}

/// Adds to `row` (one entry per patch, zeroed by the caller) the form factors from the
/// differential area at `centre` with unit `normal` to every patch, by a hemicube of
/// `deltas.resolution`; the triangles of `own_patch` are not drawn (F_ii = 0 for a plane).
///
/// The scene's hierarchy is walked once against the tangent half-space and the five faces'
/// view volumes ([`FaceVolumes`]); only the triangles of the leaves that reach a face have
/// their vertices transformed, and each is drawn on the faces its leaf reaches. A cell keeps
/// the nearest triangle, ties to the lower index, so the order of the walk does not matter:
/// the row is bit for bit [`hemicube_row_unculled`]'s.
pub fn hemicube_row(
    scene: &HemicubeScene,
    deltas: &DeltaFormFactors,
    centre: Vec3,
    normal: Vec3,
    own_patch: u32,
    scratch: &mut HemicubeScratch,
    row: &mut [f32],
) {
    debug_assert_eq!(row.len(), scene.patches);
    let (t, b) = normal.any_orthonormal_pair();
    let near = scene.near;
    let r = deltas.resolution;
    scratch.begin(r);
    let volumes = FaceVolumes::new(centre, [t, b, normal], near, r);
    let HemicubeScratch {
        transformed,
        depth,
        keys,
        ..
    } = scratch;
    scene.cull.walk(
        Reach::ALL,
        |lo, hi, reach| volumes.enter(lo, hi, reach),
        |range, reach| {
            for tri in &scene.leaf_triangles[range] {
                if tri.patch == own_patch {
                    continue;
                }
                *transformed += 1;
                // Spelled out, not `array::map` (its `try_map` closure was left out of line).
                let local = |p: Vec3| {
                    let d = p - centre;
                    Vec3::new(d.dot(t), d.dot(b), d.dot(normal))
                };
                let [p0, p1, p2] = tri.corners;
                let l = [local(p0), local(p1), local(p2)];
                let side = facing(
                    l,
                    near,
                    centre,
                    tri.corners[0],
                    tri.normal,
                    tri.double_sided,
                );
                if side == 0 {
                    continue;
                }
                let key = (tri.index << 1) | u32::from(side == 2);
                let mut faces = reach.faces;
                while faces != 0 {
                    let f = faces.trailing_zeros() as usize;
                    faces &= faces - 1;
                    let face = FACES[f];
                    let cells = face_offset(f, r)..face_offset(f + 1, r);
                    let corners = [
                        face.clip(l[0], near),
                        face.clip(l[1], near),
                        face.clip(l[2], near),
                    ];
                    draw(
                        corners,
                        [
                            outcode(corners[0]),
                            outcode(corners[1]),
                            outcode(corners[2]),
                        ],
                        face.size(r),
                        key,
                        &mut depth[cells.clone()],
                        &mut keys[cells],
                    );
                }
            }
        },
    );
    accumulate(scene, deltas, keys, row);
}

/// [`hemicube_row`] without the hierarchy, as Cohen and Greenberg drew it: every vertex
/// transformed and every triangle tested on each of the five faces, in index order. The
/// culled row is checked against it (tests, `radiosity_bench --hemicube`).
pub fn hemicube_row_unculled(
    scene: &HemicubeScene,
    deltas: &DeltaFormFactors,
    centre: Vec3,
    normal: Vec3,
    own_patch: u32,
    scratch: &mut HemicubeScratch,
    row: &mut [f32],
) {
    debug_assert_eq!(row.len(), scene.patches);
    let (t, b) = normal.any_orthonormal_pair();
    let near = scene.near;
    let r = deltas.resolution;
    let s = scratch;
    s.begin(r);
    // The scene in the hemicube's frame.
    s.transformed = scene.triangles.len();
    s.local.clear();
    s.local.extend(scene.positions.iter().map(|p| {
        let d = *p - centre;
        Vec3::new(d.dot(t), d.dot(b), d.dot(normal))
    }));
    // Which triangles can be seen at all, and from which side.
    s.side.clear();
    s.side
        .extend(scene.triangles.iter().enumerate().map(|(k, tri)| {
            if scene.triangle_patch[k] == own_patch {
                return 0;
            }
            let l = tri.map(|i| s.local[i as usize]);
            let p0 = scene.positions[tri[0] as usize];
            let double_sided = scene.triangle_double_sided[k];
            facing(l, near, centre, p0, scene.triangle_normal[k], double_sided)
        }));
    for (f, face) in FACES.iter().enumerate() {
        let (w, h) = face.size(r);
        s.clip.clear();
        s.clip.extend(s.local.iter().map(|l| face.clip(*l, near)));
        s.codes.clear();
        s.codes.extend(s.clip.iter().map(|c| outcode(*c)));
        let cells = face_offset(f, r)..face_offset(f + 1, r);
        let (depth, keys) = (&mut s.depth[cells.clone()], &mut s.keys[cells]);
        for (k, tri) in scene.triangles.iter().enumerate() {
            let side = s.side[k];
            if side == 0 {
                continue;
            }
            let key = ((k as u32) << 1) | u32::from(side == 2);
            draw(
                tri.map(|i| s.clip[i as usize]),
                tri.map(|i| s.codes[i as usize]),
                (w, h),
                key,
                depth,
                keys,
            );
        }
    }
    accumulate(scene, deltas, &s.keys, row);
}

/// Each cell adds its delta form factor to the patch it shows, face by face in [`FACES`]
/// order (the same sums in the same order, culled or not).
fn accumulate(scene: &HemicubeScene, deltas: &DeltaFormFactors, keys: &[u32], row: &mut [f32]) {
    let r = deltas.resolution;
    for f in 0..FACES.len() {
        let table = if f == 0 { &deltas.top } else { &deltas.side };
        let cells = &keys[face_offset(f, r)..face_offset(f + 1, r)];
        for (&key, &d) in cells.iter().zip(table) {
            // Backs and empty cells ([`NONE`] is odd) send nothing.
            if key & 1 == 0 {
                row[scene.triangle_id[(key >> 1) as usize] as usize] += d;
            }
        }
    }
}

/// The element-to-patch form factors `F_ej` of `mesh` by a hemicube of `resolution` at every
/// element's centre, rows in parallel (each row alone, so the matrix is the same for any thread
/// count). `near` is the near plane distance.
#[must_use]
pub fn hemicube_form_factors(mesh: &PatchMesh, resolution: u32, near: f32) -> FormFactorMatrix {
    let scene = HemicubeScene::new(mesh, near);
    let deltas = DeltaFormFactors::new(resolution);
    let receivers: Vec<Receiver> = (0..mesh.element_count())
        .map(|e| Receiver {
            centre: mesh.element_centre[e],
            normal: mesh.element_normal(e),
            patch: mesh.element_patch[e],
        })
        .collect();
    hemicube_rows(&scene, &deltas, &receivers)
}

/// A differential receiving area: its point, unit normal and patch (not drawn: F_ii = 0).
#[derive(Clone, Copy, Debug)]
pub struct Receiver {
    /// The point.
    pub centre: Vec3,
    /// Unit normal.
    pub normal: Vec3,
    /// Its own patch.
    pub patch: u32,
}

/// One [`hemicube_row`] per receiver, in parallel: the rows of a matrix (the form factors, or
/// the rows adaptive subdivision's pieces need).
#[must_use]
pub fn hemicube_rows(
    scene: &HemicubeScene,
    deltas: &DeltaFormFactors,
    receivers: &[Receiver],
) -> FormFactorMatrix {
    let mut f = FormFactorMatrix::zeros(receivers.len(), scene.patches);
    let cols = f.cols.max(1);
    f.data.par_chunks_mut(cols).enumerate().for_each_init(
        HemicubeScratch::default,
        |scratch, (e, row)| {
            let r = receivers[e];
            hemicube_row(scene, deltas, r.centre, r.normal, r.patch, scratch, row);
        },
    );
    f
}

/// Divide by w and map to the face's cells.
#[inline]
fn to_screen(c: Vec4, w: u32, h: u32) -> ScreenVertex {
    let inv_w = 1.0 / c.w;
    ScreenVertex {
        x: (c.x * inv_w + 1.0) * 0.5 * w as f32,
        y: (1.0 - c.y * inv_w) * 0.5 * h as f32,
        z: c.z * inv_w,
        inv_w,
        view_depth: c.w,
    }
}

/// Draws one triangle (clip-space corners and their outcodes) onto a face of `w x h` cells:
/// rejected when all three lie outside one plane, clipped when any does.
#[inline]
fn draw(
    corners: [Vec4; 3],
    codes: [u8; 3],
    (w, h): (u32, u32),
    key: u32,
    depth: &mut [f32],
    keys: &mut [u32],
) {
    if codes[0] & codes[1] & codes[2] != 0 {
        return;
    }
    let any = codes[0] | codes[1] | codes[2];
    if any == 0 {
        fill(corners, w, h, key, depth, keys);
    } else {
        let (poly, len) = clip_triangle_positions(corners, any);
        for j in 1..len.saturating_sub(1) {
            fill([poly[0], poly[j], poly[j + 1]], w, h, key, depth, keys);
        }
    }
}

/// Z-buffers one clipped triangle's key into the face: a cell keeps the nearer, and of two at
/// the same depth the lower key (the one an index-order pass draws first).
#[inline]
fn fill(corners: [Vec4; 3], w: u32, h: u32, key: u32, depth: &mut [f32], keys: &mut [u32]) {
    let v = [
        to_screen(corners[0], w, h),
        to_screen(corners[1], w, h),
        to_screen(corners[2], w, h),
    ];
    // Most small triangles lie between cell centres: refused before their setup (with a
    // slack above the setup's snapping to 1/4096 cell).
    let between = |a: f32, b: f32, c: f32, cells: u32| {
        !spans_a_centre(a.min(b).min(c), a.max(b).max(c), cells, 1.0 / 256.0)
    };
    if between(v[0].x, v[1].x, v[2].x, w) || between(v[0].y, v[1].y, v[2].y, h) {
        return;
    }
    let Some(setup) = EdgeSetup::new([&v[0], &v[1], &v[2]], w, h) else {
        return;
    };
    // Only cells whose centres lie in the triangle's box can be covered: often none.
    let [cx0, cy0, cx1, cy1] = setup.centres;
    if cx0 >= cx1 || cy0 >= cy1 {
        return;
    }
    let one = 1i64 << SUBPIXEL_BITS;
    let (z_o, zx, zy) = setup.plane([v[0].z, v[1].z, v[2].z], (0, 0));
    let da = setup.a.map(|a| a * one);
    let step = zx * one as f32;
    // Each row steps from the box's left edge, so z is the same sum wherever it is needed.
    let x0 = setup.bbox[0];
    for y in cy0..cy1 {
        let py = (i64::from(y) << SUBPIXEL_BITS) + one / 2;
        let px = (i64::from(x0) << SUBPIXEL_BITS) + one / 2;
        let mut e = setup.edges(px, py);
        let mut z = z_o + zx * px as f32 + zy * py as f32;
        let row = (y as u32 * w) as usize;
        for x in x0..cx1 {
            if (e[0] | e[1] | e[2]) >= 0 {
                let s = row + x as usize;
                if z > depth[s] || (z == depth[s] && key < keys[s]) {
                    depth[s] = z;
                    keys[s] = key;
                }
            }
            e = [e[0] + da[0], e[1] + da[1], e[2] + da[2]];
            z += step;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The un-normalised cells against the closed form: the top face (a 2 x 2 square at
    /// height 1 seen from below its centre) has `F = 4 / (pi sqrt 2) atan(1 / sqrt 2)` (the
    /// point-to-parallel-rectangle form factor over four quadrants), each side a quarter of the
    /// rest, all five 1. The midpoint rule's error is `c / r^2` with `c` fixed by the
    /// integrand's curvature (about 0.146 top, 0.099 side, 0.542 in all: positive, as the
    /// integrands are convex near the face centres): each error lies below `1.5 c / r^2`, above
    /// `0.5 c / r^2` past r = 4, and falls about fourfold as r doubles.
    #[test]
    fn raw_delta_form_factors_approach_the_closed_form() {
        let top_exact = 4.0 / (std::f64::consts::PI * 2f64.sqrt()) * (1.0 / 2f64.sqrt()).atan();
        let side_exact = (1.0 - top_exact) / 4.0;
        let mut last = [f64::INFINITY; 3];
        for r in [4u32, 8, 16, 32, 64, 128, 256] {
            let (top, side) = raw_delta_form_factors(r);
            let (top, side): (f64, f64) = (top.iter().sum(), side.iter().sum());
            let r2 = f64::from(r * r);
            let errors = [top - top_exact, side - side_exact, top + 4.0 * side - 1.0];
            for ((e, c), last) in errors.iter().zip([0.146, 0.099, 0.542]).zip(&mut last) {
                assert!(
                    *e > 0.5 * c / r2 && *e < 1.5 * c / r2,
                    "r {r}: error {e:e}, expected about {:e}",
                    c / r2
                );
                assert!(*e < *last / 3.5, "r {r}: error {e:e} after {last:e}");
                *last = *e;
            }
        }
    }

    #[test]
    fn delta_form_factors_sum_to_one() {
        for r in [8, 32, 64, 128] {
            let d = DeltaFormFactors::new(r);
            assert!((d.sum() - 1.0).abs() < 1e-6, "{r}: {}", d.sum());
            assert_eq!(d.top.len() as u32, r * r);
            assert_eq!(d.side.len() as u32, r * r / 2);
        }
    }
}
