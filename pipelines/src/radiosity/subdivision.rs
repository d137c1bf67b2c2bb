//! Adaptive subdivision of elements (Cohen, Greenberg, Immel and Brock 1986; FvDFH 16.13.4):
//! after the first solve, every element whose radiosity differs from its display vertices'
//! (the averages with its neighbours, or the boundary's extrapolation) by more than a share of
//! the scene's mean is split in four, and only the new elements' rows are computed: each piece
//! gathers from the patches, whose radiosities stay. Repeated up to `subdivision_levels`.
//!
//! A piece's radiosity is its parent's plus what its own row sees differently,
//! `B_c = B_p + (E_c - E_p) + rho (sum_j F_cj B_j - sum_j F_pj B_j)`: whatever the solver gave
//! the parent (hierarchical radiosity's links, progressive refinement's ambient term) stays,
//! and a uniform B stays uniform. `E_c` differs from `E_p` only by the direct light the piece
//! receives: the punctual lights' at its centre, or with the final pass its own `D_c`.
//!
//! The display has no T-junction seams: a split leaves a vertex in the middle of the edge of a
//! neighbour that was not split, and that vertex takes the value the neighbour's interpolation
//! has there (the mean of the edge's ends; its position is the edge's midpoint). Every other
//! vertex averages the leaves around it, and a vertex on a surface's boundary extrapolates
//! from each leaf at it by the chapter's rule on one element: `2 B_L - B_q` on a quad (q the
//! diagonal corner: exact for B linear across a parallelogram), `3 B_L - B_q - B_r` on a
//! triangle (its other corners).

use std::collections::HashMap;
use std::time::Instant;

use bevy_ecs::prelude::*;
use foley_engine::accel::SceneBvh;
use foley_engine::batch::WorldBatch;
use foley_engine::lighting::SceneLights;
use foley_engine::report::RenderCounts;
use glam::Vec3;
use rayon::prelude::*;

use super::final_gather::{FinalGather, direct_of, indirect_and_emitted, vertex_classes};
use super::hemicube::{DeltaFormFactors, HemicubeScene, Receiver, hemicube_rows};
use super::matrix::FormFactorMatrix;
use super::meshing::{NO_CORNER, PatchMesh, add_element};
use super::punctual::irradiance_at;
use super::ray_cast::ray_cast_row;
use super::recipe::{extent, radiance_at_vertices};
use super::solve::{Status, dot_row_f32};
use super::texture::vertex_uv_at;
use super::vertex_radiosity::{
    VertexNeighbourhood, uniform_vertex_radiosities, vertex_neighbourhood, vertex_radiosities,
};
use super::{FormFactorMethod, MAX_ELEMENTS, RadiositySettings, RadiositySolution};

/// What adaptive subdivision made of the uniform cut: the leaves' levels and roots, and the
/// vertices it added.
#[derive(Clone, Debug, Default)]
pub struct Refinement {
    /// Elements of the uniform cut.
    pub meshed: usize,
    /// Elements split (at every level).
    pub split: usize,
    /// Levels that split something.
    pub levels: u32,
    /// The split count stopped at [`MAX_ELEMENTS`].
    pub capped: bool,
    /// Form-factor rows computed (the pieces', and parents' the dense matrix did not hold).
    pub rows: u64,
    /// Per element, how many splits made it (0: an element of the uniform cut).
    pub element_level: Vec<u8>,
    /// Per element, the element of the uniform cut it lies in.
    pub element_root: Vec<u32>,
    /// The first vertex a split added (the uniform cut's are below).
    pub first_new_vertex: u32,
    /// Per added vertex, the ends of the edge it halves ([`NO_CORNER`] twice for a quad's
    /// centre).
    pub vertex_host: Vec<[u32; 2]>,
    /// The uniform cut's vertex neighbourhood: where no element around a vertex was split, the
    /// vertex keeps the chapter's rule on the grids.
    pub uniform_around: VertexNeighbourhood,
}

impl Refinement {
    /// Whether nothing was split (the mesh is its polygons' grids).
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.element_level.is_empty()
    }
}

/// Run condition of [`subdivide_elements`]: `subdivision=on`.
pub fn subdivision_on(settings: Res<RadiositySettings>) -> bool {
    settings.subdivision
}

/// Radiosity at every vertex of a split mesh (see the module notes): averages, the edge's
/// mean at a vertex in the middle of an unsplit neighbour's edge, the one-element
/// extrapolation on a boundary; clamped at 0.
#[must_use]
pub fn leaf_vertex_radiosities(
    mesh: &PatchMesh,
    around: &VertexNeighbourhood,
    element_b: &[Vec3],
) -> Vec<Vec3> {
    let nv = mesh.positions.len();
    let elements_at = |v: usize| {
        let (s, e) = around.range[v];
        &around.elements[s as usize..e as usize]
    };
    let average: Vec<Vec3> = (0..nv)
        .map(|v| {
            let at = elements_at(v);
            if at.is_empty() {
                Vec3::ZERO
            } else {
                at.iter().map(|&k| element_b[k as usize]).sum::<Vec3>() / at.len() as f32
            }
        })
        .collect();
    let r = &mesh.refinement;
    let first = r.first_new_vertex as usize;
    // The grids' rule on the uniform cut, each of its elements at its pieces' mean.
    let mut sum = vec![(Vec3::ZERO, 0.0f32); r.meshed];
    for (e, &root) in r.element_root.iter().enumerate() {
        let a = mesh.element_area[e];
        sum[root as usize].0 += element_b[e] * a;
        sum[root as usize].1 += a;
    }
    let uniform_b: Vec<Vec3> = sum
        .iter()
        .map(|(b, a)| if *a > 0.0 { *b / *a } else { Vec3::ZERO })
        .collect();
    let uniform = uniform_vertex_radiosities(mesh, first, &r.uniform_around, &uniform_b);
    let host = |v: usize| {
        (v >= first)
            .then(|| r.vertex_host[v - first])
            .filter(|h| h[0] != NO_CORNER)
    };
    // Vertices in the middle of an unsplit leaf's edge: the edge's mean. An added vertex is
    // one if some leaf around both its edge's ends has both (the neighbour across), or if it
    // halves a piece of such an edge (an end is one and the other end is that one's edge's).
    let mut on_edge = vec![false; nv];
    let mut b = average.clone();
    // Vertices are visited in the order they were made, so an edge's ends are final first.
    for v in 0..nv {
        // No element around split: the image there is the uniform cut's.
        if v < first
            && elements_at(v)
                .iter()
                .all(|&e| r.element_level[e as usize] == 0)
        {
            b[v] = uniform[v];
            continue;
        }
        if around.interior[v] {
            continue;
        }
        if let Some([x, y]) = host(v) {
            let (x, y) = (x as usize, y as usize);
            let across = elements_at(x).iter().any(|e| elements_at(y).contains(e));
            let along =
                |p: usize, q: usize| on_edge[p] && host(p).is_some_and(|h| h.contains(&(q as u32)));
            if across || along(x, y) || along(y, x) {
                on_edge[v] = true;
                b[v] = 0.5 * (b[x] + b[y]);
                continue;
            }
        }
        // Clamped here, before an edge's mean uses it.
        b[v] = extrapolated(mesh, elements_at(v), mesh.positions[v], &average, element_b)
            .max(Vec3::ZERO);
    }
    for x in &mut b {
        *x = x.max(Vec3::ZERO);
        if !x.is_finite() {
            *x = Vec3::ZERO;
        }
    }
    b
}

/// The boundary vertex at `p`: the mean over the leaves `at` it of each one's extrapolation
/// through it (`2 B_L - B_q` on a quad, `3 B_L - B_q - B_r` on a triangle; `average` at the
/// other corners).
fn extrapolated(
    mesh: &PatchMesh,
    at: &[u32],
    p: Vec3,
    average: &[Vec3],
    element_b: &[Vec3],
) -> Vec3 {
    let bits = p.to_array().map(f32::to_bits);
    let mut sum = Vec3::ZERO;
    let mut n = 0u32;
    for &e in at {
        let corners = mesh.element_corners[e as usize];
        let m = if corners[3] == NO_CORNER { 3 } else { 4 };
        let Some(k) = (0..m).find(|&k| {
            mesh.positions[corners[k] as usize]
                .to_array()
                .map(f32::to_bits)
                == bits
        }) else {
            continue;
        };
        let value = |i: usize| average[corners[(k + i) % m] as usize];
        let be = element_b[e as usize];
        sum += if m == 4 {
            2.0 * be - value(2)
        } else {
            3.0 * be - value(1) - value(2)
        };
        n += 1;
    }
    if n == 0 { Vec3::ZERO } else { sum / n as f32 }
}

/// Per element, the largest difference (any channel) between its `shown` value and its display
/// vertices' `at_vertices`.
fn corner_gap(mesh: &PatchMesh, shown: &[Vec3], at_vertices: &[Vec3]) -> Vec<f32> {
    mesh.element_corners
        .iter()
        .zip(shown)
        .map(|(corners, s)| {
            corners
                .iter()
                .filter(|&&v| v != NO_CORNER)
                .map(|&v| (at_vertices[v as usize] - *s).abs().max_element())
                .fold(0.0, f32::max)
        })
        .collect()
}

/// The vertices splits add, shared by polygon and position (a midpoint's bits do not depend
/// on the edge's direction), each with the edge it halves and its texture mean.
struct AddedVertices {
    at: HashMap<(u32, [u32; 3]), u32>,
    hosts: Vec<[u32; 2]>,
    /// Every vertex's texture mean (the mesh's, then the added ones').
    vertex_texture: Vec<Vec3>,
}

impl AddedVertices {
    /// The vertex of `polygon` at `p` (added to `mesh` if new).
    fn add(&mut self, mesh: &mut PatchMesh, polygon: u32, p: Vec3, host: [u32; 2], t: Vec3) -> u32 {
        *self
            .at
            .entry((polygon, p.to_array().map(f32::to_bits)))
            .or_insert_with(|| {
                mesh.positions.push(p);
                mesh.vertex_polygon.push(polygon);
                self.hosts.push(host);
                self.vertex_texture.push(t);
                mesh.positions.len() as u32 - 1
            })
    }

    /// The midpoint of the edge from vertex `a` to `b`.
    fn midpoint(&mut self, mesh: &mut PatchMesh, polygon: u32, a: u32, b: u32) -> u32 {
        let p = (mesh.positions[a as usize] + mesh.positions[b as usize]) * 0.5;
        let t = 0.5 * (self.vertex_texture[a as usize] + self.vertex_texture[b as usize]);
        self.add(mesh, polygon, p, [a, b], t)
    }
}

/// The four pieces of each `chosen` element of `mesh` (a quad at its edges' midpoints and its
/// centre, a triangle at its edges' midpoints), the others kept: the new mesh, and per new
/// element the old one it is or lies in and whether it is a piece.
fn split(
    mesh: &PatchMesh,
    chosen: &[bool],
    made: &mut AddedVertices,
) -> (PatchMesh, Vec<(u32, bool)>) {
    let mut next = PatchMesh {
        positions: mesh.positions.clone(),
        vertex_polygon: mesh.vertex_polygon.clone(),
        patch_area: mesh.patch_area.clone(),
        patch_centre: mesh.patch_centre.clone(),
        patch_normal: mesh.patch_normal.clone(),
        patch_corners: mesh.patch_corners.clone(),
        patch_corner_count: mesh.patch_corner_count.clone(),
        patch_polygon: mesh.patch_polygon.clone(),
        polygons: mesh.polygons.clone(),
        degenerate: mesh.degenerate,
        split_polygons: mesh.split_polygons,
        contact_segments: mesh.contact_segments,
        ..PatchMesh::default()
    };
    // Each element's display triangles (they are pushed element by element).
    let mut start = vec![0usize; mesh.element_count() + 1];
    for &e in &mesh.triangle_element {
        start[e as usize + 1] += 1;
    }
    for e in 0..mesh.element_count() {
        start[e + 1] += start[e];
    }
    let mut from = Vec::with_capacity(mesh.element_count());
    for e in 0..mesh.element_count() {
        let corners = mesh.element_corners[e];
        let patch = mesh.element_patch[e];
        if !chosen[e] {
            let index = next.element_area.len() as u32;
            for t in start[e]..start[e + 1] {
                next.triangles.push(mesh.triangles[t]);
                next.triangle_element.push(index);
            }
            next.element_area.push(mesh.element_area[e]);
            next.element_centre.push(mesh.element_centre[e]);
            next.element_corners.push(corners);
            next.element_patch.push(patch);
            from.push((e as u32, false));
            continue;
        }
        let polygon = mesh.vertex_polygon[corners[0] as usize];
        let pieces: Vec<[u32; 4]> = if corners[3] == NO_CORNER {
            let [a, b, c, _] = corners;
            let ab = made.midpoint(&mut next, polygon, a, b);
            let bc = made.midpoint(&mut next, polygon, b, c);
            let ca = made.midpoint(&mut next, polygon, c, a);
            vec![
                [a, ab, ca, NO_CORNER],
                [ab, b, bc, NO_CORNER],
                [ca, bc, c, NO_CORNER],
                [ab, bc, ca, NO_CORNER],
            ]
        } else {
            let [a, b, c, d] = corners;
            let ab = made.midpoint(&mut next, polygon, a, b);
            let bc = made.midpoint(&mut next, polygon, b, c);
            let cd = made.midpoint(&mut next, polygon, c, d);
            let da = made.midpoint(&mut next, polygon, d, a);
            let q = corners.map(|v| next.positions[v as usize]);
            let t = corners.map(|v| made.vertex_texture[v as usize]);
            let centre = made.add(
                &mut next,
                polygon,
                (q[0] + q[1] + q[2] + q[3]) * 0.25,
                [NO_CORNER; 2],
                (t[0] + t[1] + t[2] + t[3]) * 0.25,
            );
            vec![
                [a, ab, centre, da],
                [ab, b, bc, centre],
                [centre, bc, c, cd],
                [da, centre, cd, d],
            ]
        };
        for piece in pieces {
            add_element(&mut next, piece, patch);
            from.push((e as u32, true));
        }
    }
    (next, from)
}

/// First pass, after the solve (`subdivision=on`, [`subdivision_on`]; before the final pass
/// separates its direct light): splits the elements where the shown radiosity changes
/// fastest (module notes), level by level, each level's pieces gathering from the patch
/// solution by a row of their own (the hemicube or ray cast the form factors use), with the
/// final pass their own direct light and sight of the emitters. Reports
/// `subdivision_elements_before`/`_after`, `subdivision_elements_split`, `subdivision_levels`,
/// `subdivision_rows` (rows computed), `subdivision_capped` and `subdivision_microseconds`.
pub fn subdivide_elements(
    world: Res<WorldBatch>,
    lights: Res<SceneLights>,
    settings: Res<RadiositySettings>,
    mut gather: ResMut<FinalGather>,
    mut solution: ResMut<RadiositySolution>,
    mut counts: ResMut<RenderCounts>,
) {
    let s = &mut *solution;
    let usable = s
        .solution
        .as_ref()
        .is_some_and(|sol| sol.status != Status::Diverged);
    if s.stale && usable && s.mesh.refinement.is_empty() {
        let start = Instant::now();
        refine(&world, &lights, &settings, &mut gather, s);
        s.seconds.subdivision = start.elapsed().as_secs_f64();
    }
    let r = &s.mesh.refinement;
    counts.set(
        "subdivision_elements_before",
        s.mesh.uniform_element_count() as u64,
    );
    counts.set("subdivision_elements_after", s.mesh.element_count() as u64);
    counts.set("subdivision_elements_split", r.split as u64);
    counts.set("subdivision_levels", u64::from(r.levels));
    counts.set("subdivision_capped", u64::from(r.capped));
    counts.set("subdivision_rows", r.rows);
    counts.set(
        "subdivision_microseconds",
        (s.seconds.subdivision * 1e6) as u64,
    );
}

/// The per-element state a split carries to the pieces.
struct Elements {
    rho: Vec<Vec3>,
    /// The solve's emission (with the final pass, D and the ambient share).
    emission: Vec<Vec3>,
    radiosity: Vec<Vec3>,
    /// `sum_j F_ej B_j`, once computed.
    gathered: Vec<Option<Vec3>>,
    emitting: Vec<bool>,
    level: Vec<u8>,
    root: Vec<u32>,
    /// The final pass's D, E and sight (empty without it).
    direct: Vec<Vec3>,
    emitted: Vec<Vec3>,
    sight: Vec<super::final_gather::Sight>,
}

/// Splits `s`'s elements level by level and installs the leaves (nothing if none is split).
fn refine(
    world: &WorldBatch,
    lights: &SceneLights,
    settings: &RadiositySettings,
    gather: &mut FinalGather,
    s: &mut RadiositySolution,
) {
    let Some(patch_b) = s.solution.as_ref().map(|sol| sol.radiosity.clone()) else {
        return;
    };
    let original = s.mesh.clone();
    let n0 = original.element_count();
    let size = extent(&original);
    let final_pass = settings.final_gather && gather.element_direct.len() == n0;
    let scene = (settings.form_factor == FormFactorMethod::Hemicube)
        .then(|| HemicubeScene::new(&original, 1e-5 * size));
    let deltas = DeltaFormFactors::new(settings.hemicube_resolution);
    let punctual = !final_pass && !lights.punctual.is_empty();
    let bvh = (scene.is_none() || punctual).then(|| SceneBvh::build(world));
    let visible = |a: Vec3, b: Vec3| bvh.as_ref().is_some_and(|t| t.visible(a, b));
    let matrix = &s.element_form_factors;
    let dense_rows = settings.dense() && matrix.rows == n0 && matrix.cols == original.patch_count();
    let material_of = |o: u32| &world.source_materials[world.objects[o as usize].material as usize];
    let mut st = Elements {
        rho: s.element_reflectance.clone(),
        emission: s.element_emission.clone(),
        radiosity: s.element_radiosity.clone(),
        gathered: (0..n0)
            .map(|e| dense_rows.then(|| dot_row_f32(matrix.row(e), &patch_b)))
            .collect(),
        emitting: (0..n0)
            .map(|e| {
                if final_pass {
                    gather.element_emission[e].max_element() > 0.0
                } else {
                    let o = original.patch_object(original.element_patch[e] as usize);
                    material_of(o).emission.max_element() > 0.0
                }
            })
            .collect(),
        level: vec![0; n0],
        root: (0..n0 as u32).collect(),
        direct: if final_pass {
            gather.element_direct.clone()
        } else {
            Vec::new()
        },
        emitted: if final_pass {
            gather.element_emission.clone()
        } else {
            Vec::new()
        },
        sight: if final_pass {
            gather.element_sight.clone()
        } else {
            Vec::new()
        },
    };
    let np = original.patch_count();
    // Rows in blocks of at most 16 M entries (64 MB), each dotted with the patch solution.
    let block = (16_000_000 / np.max(1)).clamp(1, 4096);
    let gathered_at = |mesh: &PatchMesh, es: &[u32]| -> Vec<Vec3> {
        let mut out = Vec::with_capacity(es.len());
        for es in es.chunks(block) {
            let rows = match &scene {
                Some(scene) => {
                    let receivers: Vec<Receiver> = es
                        .iter()
                        .map(|&e| Receiver {
                            centre: mesh.element_centre[e as usize],
                            normal: mesh.element_normal(e as usize),
                            patch: mesh.element_patch[e as usize],
                        })
                        .collect();
                    hemicube_rows(scene, &deltas, &receivers)
                }
                None => {
                    let mut f = FormFactorMatrix::zeros(es.len(), np);
                    f.data
                        .par_chunks_mut(np.max(1))
                        .zip(es)
                        .for_each(|(row, &e)| {
                            ray_cast_row(
                                mesh,
                                e as usize,
                                settings.ray_samples,
                                1e-4 * size,
                                &visible,
                                row,
                            );
                        });
                    f
                }
            };
            out.par_extend(
                (0..es.len())
                    .into_par_iter()
                    .map(|k| dot_row_f32(rows.row(k), &patch_b)),
            );
        }
        out
    };
    let irradiance = |mesh: &PatchMesh, e: usize| {
        irradiance_at(
            mesh.element_centre[e],
            mesh.element_normal(e),
            &lights.punctual,
            1e-4 * size,
            1e3 * size,
            &visible,
        )
    };
    let levels = settings.subdivision_levels;
    let mut leaf = original.clone();
    let mut around = s.around.clone();
    let mut made = AddedVertices {
        at: HashMap::new(),
        hosts: Vec::new(),
        vertex_texture: s.vertex_texture.clone(),
    };
    let mut refinement = Refinement {
        meshed: n0,
        first_new_vertex: original.positions.len() as u32,
        uniform_around: s.around.clone(),
        ..Refinement::default()
    };
    for _ in 0..levels {
        let shown = if final_pass {
            indirect_and_emitted(&st.radiosity, &st.direct, &st.emitted)
        } else {
            st.radiosity.clone()
        };
        let at_vertices = vertex_radiosities(&leaf, &around, &shown);
        let (power, area) = (0..leaf.element_count()).filter(|&e| !st.emitting[e]).fold(
            (0.0f64, 0.0f64),
            |(p, a), e| {
                let w = f64::from(leaf.element_area[e]);
                (p + w * f64::from(shown[e].element_sum()) / 3.0, a + w)
            },
        );
        let threshold =
            (f64::from(settings.subdivision_tolerance) * power / area.max(1e-30)) as f32;
        if !(threshold > 0.0 && threshold.is_finite()) {
            break;
        }
        let gap = corner_gap(&leaf, &shown, &at_vertices);
        let chosen: Vec<bool> = (0..leaf.element_count())
            .map(|e| u32::from(st.level[e]) < levels && !st.emitting[e] && gap[e] > threshold)
            .collect();
        let count = chosen.iter().filter(|c| **c).count();
        if count == 0 {
            break;
        }
        if (leaf.element_count() + 3 * count) as f64 > MAX_ELEMENTS {
            refinement.capped = true;
            break;
        }
        // The parents' own rows, where the dense matrix does not hold them.
        let missing: Vec<u32> = (0..leaf.element_count() as u32)
            .filter(|&e| chosen[e as usize] && st.gathered[e as usize].is_none())
            .collect();
        for (e, g) in missing.iter().zip(gathered_at(&leaf, &missing)) {
            st.gathered[*e as usize] = Some(g);
        }
        refinement.rows += missing.len() as u64;
        let parent_irradiance: HashMap<u32, Vec3> = if punctual {
            (0..leaf.element_count() as u32)
                .filter(|&e| chosen[e as usize])
                .map(|e| (e, irradiance(&leaf, e as usize)))
                .collect()
        } else {
            HashMap::new()
        };
        let (next, from) = split(&leaf, &chosen, &mut made);
        let pieces: Vec<u32> = (0..from.len() as u32)
            .filter(|&i| from[i as usize].1)
            .collect();
        let gathered = gathered_at(&next, &pieces);
        refinement.rows += pieces.len() as u64;
        let rho: Vec<Vec3> = from.iter().map(|&(o, _)| st.rho[o as usize]).collect();
        let (direct, sight) = if final_pass {
            direct_of(&*gather, &next, &rho, &pieces)
        } else {
            (Vec::new(), Vec::new())
        };
        let mut nx = Elements {
            rho,
            emission: Vec::with_capacity(from.len()),
            radiosity: Vec::with_capacity(from.len()),
            gathered: Vec::with_capacity(from.len()),
            emitting: Vec::with_capacity(from.len()),
            level: Vec::with_capacity(from.len()),
            root: Vec::with_capacity(from.len()),
            direct: Vec::new(),
            emitted: Vec::new(),
            sight: Vec::new(),
        };
        let mut k = 0;
        for (i, &(o, piece)) in from.iter().enumerate() {
            let o = o as usize;
            nx.emitting.push(st.emitting[o]);
            nx.root.push(st.root[o]);
            if final_pass {
                nx.emitted.push(st.emitted[o]);
            }
            if !piece {
                nx.emission.push(st.emission[o]);
                nx.radiosity.push(st.radiosity[o]);
                nx.gathered.push(st.gathered[o]);
                nx.level.push(st.level[o]);
                if final_pass {
                    nx.direct.push(st.direct[o]);
                    nx.sight.push(st.sight[o]);
                }
                continue;
            }
            let rho = nx.rho[i];
            let received = if final_pass {
                direct[k] - st.direct[o]
            } else if punctual {
                rho * (irradiance(&next, i) - parent_irradiance[&(o as u32)])
            } else {
                Vec3::ZERO
            };
            let g = gathered[k];
            let parent_g = st.gathered[o].unwrap_or(g);
            nx.emission.push(st.emission[o] + received);
            nx.radiosity
                .push((st.radiosity[o] + received + rho * (g - parent_g)).max(Vec3::ZERO));
            nx.gathered.push(Some(g));
            nx.level.push(st.level[o] + 1);
            if final_pass {
                nx.direct.push(direct[k]);
                nx.sight.push(sight[k]);
            }
            k += 1;
        }
        refinement.split += count;
        refinement.levels += 1;
        around = vertex_neighbourhood(&next, settings.crease_angle_deg.to_radians());
        leaf = next;
        st = nx;
        // The refinement record before the next level's vertex values use it.
        refinement.element_level.clone_from(&st.level);
        refinement.element_root.clone_from(&st.root);
        refinement.vertex_host.clone_from(&made.hosts);
        leaf.refinement = refinement.clone();
    }
    if refinement.split == 0 {
        return;
    }
    let first = refinement.first_new_vertex as usize;
    leaf.refinement = refinement;
    s.vertex_uv
        .extend((first..leaf.positions.len()).map(|v| vertex_uv_at(world, &leaf, v)));
    s.vertex_texture = made.vertex_texture;
    s.mesh = leaf;
    s.around = around;
    s.element_reflectance = st.rho;
    s.element_emission = st.emission;
    s.element_radiosity = st.radiosity;
    if final_pass {
        gather.vertex_sight = vertex_classes(&s.mesh, &st.sight);
        gather.element_direct = st.direct;
        gather.element_emission = st.emitted;
        gather.element_sight = st.sight;
    }
    s.vertex_radiance = radiance_at_vertices(s, &s.element_radiosity);
}
