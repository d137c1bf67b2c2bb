//! The recipe of `radiosity` (FvDFH 16.13): the chapter's stage list with the view-independent
//! first pass after the modeling transform.
//!
//! 1. Traverse database (the punctual lights, when there are any).
//! 2. Modeling transform, then the first pass, skipped unless geometry, a material, a punctual
//!    light or a setting changed: mesh into patches, form factors, shoot the punctual lights,
//!    solve, vertex radiosities, publish the `Patch` components.
//! 3. Trivial accept/reject: the elements of objects inside the view volume.
//! 4. Lighting: none (the radiosities are the shading).
//! 5. Viewing transform: display vertices to clip space, radiance attached.
//! 6. Clip. 7. Divide by w and map to the viewport.
//! 8. Rasterize: z-buffer, radiance interpolated (Gouraud).
//! 9. Display.

use std::time::Instant;

use bevy_ecs::prelude::*;
use bevy_ecs::schedule::ScheduleLabel;
use bevy_ecs::schedule::common_conditions::not;
use foley_engine::accel::{Ray, SceneBvh};
use foley_engine::batch::{WorldBatch, WorldOrigin, choose_world_origin, transform_to_world};
use foley_engine::display::overflow::{apply_overflow, apply_overflow_control};
use foley_engine::features::SceneFeatures;
use foley_engine::io::image_io::write_png;
use foley_engine::lighting::sources::sample_area_lights;
use foley_engine::lighting::{SceneLights, collect_lights};
use foley_engine::memory::MemoryLimit;
use foley_engine::raster::stages::{
    clip_triangles, divide_and_map_to_viewport, reject_outside_view_volume, transform_to_clip,
};
use foley_engine::recipe::Recipe;
use foley_engine::report::{Convergence, Reference, RenderCounts};
use foley_engine::scene::{
    Ambient, Framebuffer, Overflow, Patch, RenderSettings, View, propagate_transforms, select_view,
};
use foley_engine::shading::bumped::build_tangent_frames;
use foley_engine::shading::gouraud::light_vertices;
use foley_engine::stage::StageSystems::{self, *};
use glam::Vec3;
use rayon::prelude::*;

use crate::PipelineError;

use super::ambient::{reflected_ambient_light, reflected_ambient_light_seen};
use super::detail_cover::element_materials;
use super::display::{
    RADIANCE_ATTRIBUTES, list_elements_in_view, preview_image, rasterize_radiance,
    transform_elements_to_clip,
};
use super::final_gather::{final_gather_on, gather_direct_light, separate_direct_light};
use super::hemicube::hemicube_form_factors;
use super::hierarchy::ElementHierarchy;
use super::links::{LinkSettings, refine_links};
use super::matrix::{check_rows, patch_form_factors};
use super::meshing::{PatchMesh, mesh_surfaces};
use super::openings::{OPENING_RAYS, seen_by_rays};
use super::punctual::reflected_direct_light;
use super::ray_cast::ray_cast_form_factors;
use super::shot_rows::{shoot_progressively, shot_bytes};
use super::solve::progressive::ambient_term;
use super::solve::{
    HierarchicalSystem, RadiosityEquation, ShootingSystem, Solution, Status, Step, Stopping,
    dot_row_f32, narrow, solve_gauss_seidel, solve_hierarchical, solve_jacobi, solve_progressive,
};
use super::solver_choice::fit_solver;
use super::subdivision::{subdivide_elements, subdivision_on};
use super::texture::{element_detail, patch_reflectance};
use super::vertex_gather::{gather_indirect_at_vertices, vertex_gather_on};
use super::vertex_radiosity::{vertex_neighbourhood, vertex_radiosities};
use super::{FirstPassKey, FormFactorMethod, RadiositySettings, RadiositySolution, SolverKind};

/// Schedule label of `radiosity`.
#[derive(ScheduleLabel, Debug, Clone, PartialEq, Eq, Hash)]
pub struct Radiosity;

/// The scene's extent (largest side of the mesh's bounds), metres; 1 for an empty mesh.
pub(super) fn extent(mesh: &PatchMesh) -> f32 {
    let (lo, hi) = mesh
        .positions
        .iter()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(*p), hi.max(*p))
        });
    if lo.x <= hi.x {
        (hi - lo).max_element().max(1e-6)
    } else {
        1.0
    }
}

/// First pass, step 1: decides whether the first pass runs (the world batch changed since this
/// system last ran, or the settings or punctual lights differ from the last run's), and
/// if so cuts the surfaces into patches and elements with their rho and E. Reports
/// `radiosity_first_pass` (0 or 1) and `radiosity_first_pass_runs` (so far).
pub fn mesh_into_patches(
    world: Res<WorldBatch>,
    lights: Res<SceneLights>,
    ambient: Option<Res<Ambient>>,
    mut settings: ResMut<RadiositySettings>,
    limit: Option<Res<MemoryLimit>>,
    mut solution: ResMut<RadiositySolution>,
    mut counts: ResMut<RenderCounts>,
) {
    let mut key = FirstPassKey {
        settings: settings.clone(),
        lights: lights.punctual.clone(),
        ambient: ambient.map_or(Vec3::ZERO, |a| a.0),
    };
    let s = &mut *solution;
    s.stale = world.is_changed() || s.key.as_ref() != Some(&key);
    counts.set("radiosity_first_pass", u64::from(s.stale));
    if s.stale {
        s.runs += 1;
        let start = Instant::now();
        s.mesh = mesh_surfaces(&world, settings.patch_size, settings.element_size());
        // The solver rule again, on the mesh's own counts (the estimate `configure` judged
        // by can be far below them); a switch of the default solver is kept in the key, so
        // the next frame is not stale for it.
        let limit = limit.map_or_else(MemoryLimit::detect, |l| *l);
        let fitted = fit_mesh(&mut settings, &s.mesh, &limit);
        key.settings.clone_from(&settings);
        // A refused mesh is not drawn: its neighbourhoods are not needed (the refusal below
        // resets them).
        if fitted.is_ok() {
            s.around = vertex_neighbourhood(&s.mesh, settings.crease_angle_deg.to_radians());
        }
        let mesh = &s.mesh;
        match fitted.and_then(|()| element_detail(&world, mesh)) {
            Ok(detail) => {
                let (rho, emission) = element_materials(&world, mesh, &detail.element_reflectance);
                s.patch_reflectance = patch_reflectance(mesh, &rho);
                s.vertex_texture = vertex_radiosities(mesh, &s.around, &detail.element_texture);
                s.element_reflectance = rho;
                // A patch emits E = pi L_e (one-sided, from its front).
                s.element_emission = emission
                    .into_iter()
                    .map(|l| std::f32::consts::PI * l)
                    .collect();
                s.vertex_uv = detail.vertex_uv;
                s.refused = None;
            }
            Err(why) => {
                // Nothing to solve or draw; the render returns `why`.
                s.refused = Some(why);
                s.stale = false;
                s.mesh = PatchMesh::default();
                s.around = vertex_neighbourhood(&s.mesh, 0.0);
                s.patch_reflectance.clear();
                s.element_reflectance.clear();
                s.element_emission.clear();
                s.vertex_uv.clear();
                s.vertex_texture.clear();
                s.element_radiosity.clear();
                s.vertex_radiance.clear();
                s.solution = None;
            }
        }
        if settings.solver != SolverKind::Hierarchical {
            s.hierarchy = Default::default();
            s.links = Default::default();
        }
        if !settings.dense() {
            // Progressive and hierarchical radiosity keep no matrix: drop the last dense run's.
            s.element_form_factors = Default::default();
            s.patch_form_factors = None;
            s.checks = Default::default();
        }
        s.key = Some(key);
        s.seconds.meshing = start.elapsed().as_secs_f64();
    }
    counts.set("radiosity_first_pass_runs", s.runs);
    counts.set("patches", s.mesh.patch_count() as u64);
    // The uniform cut's count (adaptive subdivision reports its own).
    counts.set("elements", s.mesh.uniform_element_count() as u64);
    counts.set("patches_degenerate", s.mesh.degenerate);
    counts.set("contact_segments", s.mesh.contact_segments);
    counts.set("polygons_split_at_contacts", s.mesh.split_polygons);
}

/// [`fit_solver`] on `mesh`'s counts; the refusal names the size setting as `configure`'s
/// does. `settings` is written only when the default solver changes.
fn fit_mesh(
    settings: &mut ResMut<RadiositySettings>,
    mesh: &PatchMesh,
    limit: &MemoryLimit,
) -> Result<(), String> {
    let (elements, patches) = (mesh.element_count(), mesh.patch_count());
    let mut fitted = RadiositySettings::clone(settings);
    let what = format!("the mesh of {elements} elements and {patches} patches");
    let result = fit_solver(
        &mut fitted,
        elements as f64,
        patches as f64,
        limit,
        &what,
        "use a larger size",
    );
    if fitted.solver != settings.solver {
        settings.solver = fitted.solver;
    }
    result.map_err(|why| {
        PipelineError::setting(
            settings.size_key(),
            &settings.element_size().to_string(),
            why,
        )
        .to_string()
    })
}

/// The visibility test of the ray-cast form factors and the lights' shadows: the scene BVH
/// of `foley_engine::accel` (watertight, the ray tracer's) over the world's triangles.
fn visibility_of(world: &WorldBatch) -> SceneBvh {
    SceneBvh::build(world)
}

/// Run condition of [`compute_form_factors`]: a gathering solver (Jacobi, Gauss-Seidel) needs
/// the matrix; progressive refinement computes its rows shot by shot.
pub fn dense_form_factors(settings: Res<RadiositySettings>) -> bool {
    settings.dense()
}

/// First pass, step 2 (gathering solvers only, [`dense_form_factors`]): the element-to-patch
/// form factors (hemicube or ray cast), the patch matrix, and the row checks, reported in millionths: `form_factor_self_max_ppm` (F_ii),
/// `form_factor_row_sum_min_ppm`/`_max_ppm`/`_mean_ppm`, `form_factor_reciprocity_ppm`,
/// `form_factor_invalid`.
pub fn compute_form_factors(
    world: Res<WorldBatch>,
    settings: Res<RadiositySettings>,
    mut solution: ResMut<RadiositySolution>,
    mut counts: ResMut<RenderCounts>,
) {
    let s = &mut *solution;
    if s.stale {
        let start = Instant::now();
        let mesh = &s.mesh;
        let size = extent(mesh);
        s.element_form_factors = match settings.form_factor {
            FormFactorMethod::Hemicube => {
                hemicube_form_factors(mesh, settings.hemicube_resolution, 1e-5 * size)
            }
            FormFactorMethod::RayCast => {
                let bvh = visibility_of(&world);
                ray_cast_form_factors(mesh, settings.ray_samples, 1e-4 * size, &|a, b| {
                    bvh.visible(a, b)
                })
            }
        };
        let identity = mesh
            .element_patch
            .iter()
            .enumerate()
            .all(|(e, &p)| e == p as usize)
            && mesh.element_count() == mesh.patch_count();
        s.patch_form_factors =
            (!identity).then(|| patch_form_factors(&s.element_form_factors, mesh));
        s.checks = check_rows(s.patch_matrix(), &s.mesh.patch_area);
        s.seconds.form_factors = start.elapsed().as_secs_f64();
    }
    let ppm = |x: f64| (x.max(0.0) * 1e6).round() as u64;
    let c = s.checks;
    counts.set("form_factor_self_max_ppm", ppm(c.self_max));
    counts.set("form_factor_row_sum_min_ppm", ppm(c.row_sum_min));
    counts.set("form_factor_row_sum_max_ppm", ppm(c.row_sum_max));
    counts.set("form_factor_row_sum_mean_ppm", ppm(c.row_sum_mean));
    counts.set("form_factor_reciprocity_ppm", ppm(c.reciprocity));
    counts.set("form_factor_invalid", c.invalid);
    counts.set(
        "form_factor_microseconds",
        (s.seconds.form_factors * 1e6) as u64,
    );
    counts.set(
        "form_factor_bytes",
        (s.element_form_factors.bytes() + s.patch_form_factors.as_ref().map_or(0, |f| f.bytes()))
            as u64,
    );
}

/// Run condition of [`link_elements`]: hierarchical radiosity's links replace the matrix.
pub fn hierarchical_links(settings: Res<RadiositySettings>) -> bool {
    settings.solver == SolverKind::Hierarchical
}

/// First pass, step 3c (hierarchical radiosity only, [`hierarchical_links`]; after the lights
/// and the ambient term, as its oracle needs E): a quadtree per polygon down to the elements
/// and the links between them (HSA91), visibility by the scene BVH. Links are refined twice:
/// by the form factor alone (at 4 `link_epsilon`), solved to 1e-2, then again by B·F with each
/// source's radiosity over the scene's mean from that solution. Reports `hierarchical_nodes`,
/// `hierarchical_links`, `hierarchical_rays` (both refinements), `hierarchical_bytes` (nodes
/// and links) and `form_factor_bytes` (the same).
pub fn link_elements(
    world: Res<WorldBatch>,
    settings: Res<RadiositySettings>,
    mut solution: ResMut<RadiositySolution>,
    mut counts: ResMut<RenderCounts>,
) {
    let s = &mut *solution;
    if s.stale {
        let start = Instant::now();
        s.hierarchy = ElementHierarchy::new(&s.mesh);
        let bvh = visibility_of(&world);
        let link = LinkSettings {
            epsilon: settings.link_epsilon,
            rays: settings.link_rays,
            offset: 1e-4 * extent(&s.mesh),
        };
        let visible = |a: Vec3, b: Vec3| bvh.visible(a, b);
        // The rough pass at four times the threshold: its B only weighs the oracle.
        let rough_link = LinkSettings {
            epsilon: (4.0 * link.epsilon).min(0.5),
            ..link
        };
        let by_form_factor = refine_links(&s.hierarchy, &s.mesh, rough_link, None, &visible);
        // A rough solution for the B·F oracle.
        let rough = {
            let sys = HierarchicalSystem {
                hierarchy: &s.hierarchy,
                links: &by_form_factor,
                elements: ShootingSystem {
                    element_area: &s.mesh.element_area,
                    element_reflectance: &s.element_reflectance,
                    element_emission: &s.element_emission,
                    element_patch: &s.mesh.element_patch,
                    patch_area: &s.mesh.patch_area,
                },
            };
            let stop = Stopping {
                tolerance: 1e-2,
                max_iterations: 200,
                deadline: None,
            };
            solve_hierarchical(&sys, &stop, &mut |_| {}).element_radiosity
        };
        let brightness: Vec<f32> = rough.iter().map(|b| b.x + b.y + b.z).collect();
        let (power, area) = brightness
            .iter()
            .zip(&s.mesh.element_area)
            .fold((0.0f64, 0.0f64), |(p, a), (b, e)| {
                (p + f64::from(*b) * f64::from(*e), a + f64::from(*e))
            });
        let mean = if area > 0.0 { power / area } else { 0.0 };
        s.links = if mean > 0.0 && mean.is_finite() {
            let weight: Vec<f32> = s
                .hierarchy
                .pull(&brightness)
                .iter()
                .map(|b| (f64::from(*b) / mean) as f32)
                .collect();
            let mut by_brightness =
                refine_links(&s.hierarchy, &s.mesh, link, Some(&weight), &visible);
            by_brightness.rays += by_form_factor.rays;
            by_brightness
        } else {
            by_form_factor
        };
        s.seconds.form_factors = start.elapsed().as_secs_f64();
    }
    let bytes = (s.hierarchy.bytes() + s.links.bytes()) as u64;
    counts.set("hierarchical_nodes", s.hierarchy.nodes.len() as u64);
    counts.set("hierarchical_links", s.links.links.len() as u64);
    counts.set("hierarchical_rays", s.links.rays);
    counts.set("hierarchical_bytes", bytes);
    counts.set("form_factor_bytes", bytes);
    counts.set(
        "form_factor_microseconds",
        (s.seconds.form_factors * 1e6) as u64,
    );
}

/// First pass, step 3: the punctual lights shot onto the patches first; what the elements
/// reflect of their direct light joins E.
pub fn shoot_punctual_lights(
    world: Res<WorldBatch>,
    lights: Res<SceneLights>,
    mut solution: ResMut<RadiositySolution>,
) {
    let s = &mut *solution;
    if !s.stale || lights.punctual.is_empty() {
        return;
    }
    let start = Instant::now();
    let size = extent(&s.mesh);
    let bvh = visibility_of(&world);
    let reflected = reflected_direct_light(
        &s.mesh,
        &s.element_reflectance,
        &lights.punctual,
        1e-4 * size,
        1e3 * size,
        &|a, b| bvh.visible(a, b),
    );
    for (e, r) in s.element_emission.iter_mut().zip(reflected) {
        *e += r;
    }
    s.seconds.lights = start.elapsed().as_secs_f64();
}

/// First pass, step 3b: what the elements reflect of the ambient light `I_a` arriving from
/// the open environment (the share of their hemisphere no patch covers) joins E.
pub fn receive_ambient_light(
    world: Res<WorldBatch>,
    settings: Res<RadiositySettings>,
    mut solution: ResMut<RadiositySolution>,
    mut counts: ResMut<RenderCounts>,
) {
    let s = &mut *solution;
    let ambient = s.key.as_ref().map_or(Vec3::ZERO, |k| k.ambient);
    if !s.stale || ambient == Vec3::ZERO {
        return;
    }
    let reflected = if settings.dense() {
        reflected_ambient_light(&s.element_form_factors, &s.element_reflectance, ambient)
    } else {
        // No matrix: each element's row sum by rays (a hemicube each would cost the matrix).
        let bvh = visibility_of(&world);
        let blocked = |origin: Vec3, direction: Vec3| {
            Ray::new(origin, direction, 0.0, f32::INFINITY).is_ok_and(|r| bvh.occluded(&r, None))
        };
        let seen = seen_by_rays(&s.mesh, 1e-4 * extent(&s.mesh), &blocked);
        counts.set(
            "ambient_opening_rays",
            s.mesh.element_count() as u64 * u64::from(OPENING_RAYS),
        );
        reflected_ambient_light_seen(&seen, &s.element_reflectance, ambient)
    };
    for (e, r) in s.element_emission.iter_mut().zip(reflected) {
        *e += r;
    }
}

/// Patch emission from element emission, area-weighted.
pub(super) fn patch_emission(mesh: &PatchMesh, element: &[Vec3]) -> Vec<Vec3> {
    let mut out = vec![Vec3::ZERO; mesh.patch_count()];
    for (e, &p) in mesh.element_patch.iter().enumerate() {
        out[p as usize] += element[e] * mesh.element_area[e];
    }
    for (p, o) in out.iter_mut().enumerate() {
        *o /= mesh.patch_area[p];
    }
    out
}

/// Element radiosities from the patch solution: `B_e = E_e + rho_e sum_j F_ej B_j`
/// (substructuring; with one element per patch, one more Jacobi step).
fn gather_elements(s: &RadiositySolution, patch_b: &[Vec3]) -> Vec<Vec3> {
    let f = &s.element_form_factors;
    (0..s.mesh.element_count())
        .into_par_iter()
        .map(|e| s.element_emission[e] + s.element_reflectance[e] * dot_row_f32(f.row(e), patch_b))
        .collect()
}

/// Radiance at the display vertices from element radiosities.
pub(super) fn radiance_at_vertices(s: &RadiositySolution, element_b: &[Vec3]) -> Vec<Vec3> {
    vertex_radiosities(&s.mesh, &s.around, element_b)
        .into_iter()
        .map(|b| b * std::f32::consts::FRAC_1_PI)
        .collect()
}

/// First pass, step 4: solves `B = E + rho F B` over the patches with the chosen solver,
/// recording every step in [`Convergence`] (with the preview's error against the reference,
/// when one is given, for progressive refinement with its ambient term); then gathers element
/// radiosities and vertex radiances. Reports `iterations`, `radiosity_converged`,
/// `radiosity_diverged`, `radiosity_iteration_cap`, `radiosity_time_budget`,
/// `radiosity_ambient_estimate` (an unconverged progressive image carries the ambient term),
/// `radiosity_residual_ppm`, and for progressive refinement
/// `radiosity_first_image_microseconds` (from the render's start to the first shot's image,
/// with the ambient term, made whether or not it is written).
#[allow(clippy::too_many_arguments)]
pub fn solve_radiosity(
    settings: Res<RadiositySettings>,
    render: Res<RenderSettings>,
    view: Res<View>,
    world: Res<WorldBatch>,
    reference: Option<Res<Reference>>,
    convergence: Option<ResMut<Convergence>>,
    overflow: Option<Res<Overflow>>,
    mut solution: ResMut<RadiositySolution>,
    mut counts: ResMut<RenderCounts>,
) {
    let s = &mut *solution;
    if s.stale {
        let start = Instant::now();
        s.patch_emission = patch_emission(&s.mesh, &s.element_emission);
        let mut convergence = convergence;
        let deadline = render.time_budget.and_then(|t| {
            let started = convergence.as_ref().map_or(start, |c| c.started);
            started.checked_add(std::time::Duration::from_secs_f64(t))
        });
        let stop = Stopping {
            tolerance: settings.tolerance,
            max_iterations: settings.iteration_cap(s.mesh.patch_count()),
            deadline,
        };
        let progressive = settings.solver == SolverKind::Progressive;
        // Shooting and hierarchical radiosity report element radiosities, the others patches'.
        let per_element = progressive || settings.solver == SolverKind::Hierarchical;
        let solved = {
            let s_ref = &*s;
            let eq = RadiosityEquation {
                form_factors: s_ref.patch_matrix(),
                area: &s_ref.mesh.patch_area,
                reflectance: &s_ref.patch_reflectance,
                emission: &s_ref.patch_emission,
            };
            // Intermediate images when they are scored (a reference of the view's size) or
            // written (`progressive_images`): every step progressive refinement reports (shots
            // 1, 2, 4, ... and every n/4), a gathering solver's first 16 sweeps and powers of two.
            let score = reference
                .as_deref()
                .filter(|r| (r.width, r.height) == (view.width, view.height));
            let dir = settings.progressive_images.as_deref();
            let mut written = 0u64;
            let mut write_failed = None;
            // Progressive refinement's first displayable image (one shot, the ambient term)
            // is always made, and timed from the render's start.
            let started = convergence.as_ref().map_or(start, |c| c.started);
            let mut first_image = None;
            let mut observe = |step: &Step| {
                let k = step.iteration;
                let wanted = progressive || k < 16 || k.is_power_of_two();
                let first = progressive && k == 1;
                if !first && (!wanted || (score.is_none() && dir.is_none())) {
                    if let Some(c) = convergence.as_deref_mut() {
                        c.record(k, step.residual, Some(step.unshot), None);
                    }
                    return;
                }
                let mut b = narrow(step.radiosity);
                // Shooting reports elements; the gathering solvers patches.
                let (area, rho) = if per_element {
                    (&s_ref.mesh.element_area[..], &s_ref.element_reflectance[..])
                } else {
                    (eq.area, eq.reflectance)
                };
                if progressive && settings.ambient {
                    let ambient = ambient_term(area, rho, step.unshot_radiosity).as_vec3();
                    for (bi, rho) in b.iter_mut().zip(rho) {
                        *bi += *rho * ambient;
                    }
                }
                let eb = if per_element {
                    b
                } else {
                    gather_elements(s_ref, &b)
                };
                let radiance = radiance_at_vertices(s_ref, &eb);
                let image = preview_image(&view, &render, &world, &s_ref.mesh, &radiance);
                if first {
                    first_image = Some(started.elapsed());
                }
                let error = score.map(|r| {
                    r.rel_l2(view.width, view.height, &image)
                        .unwrap_or(f64::NAN)
                });
                if let Some(dir) = dir {
                    let path = dir.join(format!("iteration_{k:06}.png"));
                    match write_preview(&path, view.width, view.height, image, overflow.as_deref())
                    {
                        Ok(()) => written += 1,
                        Err(e) => write_failed = Some(e),
                    }
                }
                if let Some(c) = convergence.as_deref_mut() {
                    c.record(k, step.residual, Some(step.unshot), error);
                }
            };
            let solved = match settings.solver {
                SolverKind::Jacobi => Solved::Patches(solve_jacobi(&eq, &stop, &mut observe)),
                SolverKind::GaussSeidel => {
                    Solved::Patches(solve_gauss_seidel(&eq, &stop, &mut observe))
                }
                SolverKind::Progressive => {
                    let every = (s_ref.mesh.patch_count() as u64 / 4).max(1);
                    let bvh = (settings.form_factor == FormFactorMethod::RayCast)
                        .then(|| visibility_of(&world));
                    Solved::Elements(shoot_progressively(
                        &s_ref.mesh,
                        &s_ref.element_reflectance,
                        &s_ref.element_emission,
                        &settings,
                        extent(&s_ref.mesh),
                        bvh.as_ref(),
                        &stop,
                        every,
                        &mut observe,
                    ))
                }
                SolverKind::Hierarchical => {
                    let sys = HierarchicalSystem {
                        hierarchy: &s_ref.hierarchy,
                        links: &s_ref.links,
                        elements: ShootingSystem {
                            element_area: &s_ref.mesh.element_area,
                            element_reflectance: &s_ref.element_reflectance,
                            element_emission: &s_ref.element_emission,
                            element_patch: &s_ref.mesh.element_patch,
                            patch_area: &s_ref.mesh.patch_area,
                        },
                    };
                    Solved::Hierarchical(solve_hierarchical(&sys, &stop, &mut observe))
                }
            };
            if dir.is_some() {
                counts.set("progressive_images_written", written);
            }
            if let Some(t) = first_image {
                counts.set("radiosity_first_image_microseconds", t.as_micros() as u64);
            }
            if let Some(e) = write_failed {
                // No report warning channel from a system: count it and say it once.
                counts.set("progressive_images_failed", 1);
                eprintln!("warning: progressive_images: {e}");
            }
            solved
        };
        let (solved, element_b) = match solved {
            Solved::Patches(solved) => {
                let b = gather_elements(s, &solved.radiosity);
                (solved, b)
            }
            Solved::Hierarchical(h) => {
                let b = h.element_radiosity;
                (h.patches, b)
            }
            Solved::Elements(shot) => {
                // The image shows the final solution, with the ambient term if shooting
                // stopped early.
                let mut b = shot.element_radiosity;
                if settings.ambient && shot.patches.status != Status::Converged {
                    let unshot = super::solve::widen(&shot.element_unshot);
                    let ambient =
                        ambient_term(&s.mesh.element_area, &s.element_reflectance, &unshot)
                            .as_vec3();
                    for (b, rho) in b.iter_mut().zip(&s.element_reflectance) {
                        *b += *rho * ambient;
                    }
                }
                counts.set(
                    "form_factor_bytes",
                    shot_bytes(
                        s.mesh.element_count() as f64,
                        s.mesh.triangles.len() as f64,
                        s.mesh.positions.len() as f64,
                        settings.hemicube_resolution,
                    ) as u64,
                );
                (shot.patches, b)
            }
        };
        s.element_radiosity = if solved.status == Status::Diverged {
            // No meaningful answer: show the emitters only, never NaN.
            s.element_emission.clone()
        } else {
            element_b
        };
        s.vertex_radiance = radiance_at_vertices(s, &s.element_radiosity);
        s.solution = Some(solved);
        s.seconds.solve = start.elapsed().as_secs_f64();
    }
    if let Some(sol) = &s.solution {
        counts.set("iterations", sol.iterations);
        counts.set(
            "radiosity_converged",
            u64::from(sol.status == Status::Converged),
        );
        counts.set(
            "radiosity_diverged",
            u64::from(sol.status == Status::Diverged),
        );
        counts.set(
            "radiosity_iteration_cap",
            u64::from(sol.status == Status::IterationCap),
        );
        counts.set(
            "radiosity_time_budget",
            u64::from(sol.status == Status::TimeBudget),
        );
        // Progressive refinement stopped early shows its unshot energy as the ambient term:
        // an estimate of the missing interreflection, not a darker image.
        counts.set(
            "radiosity_ambient_estimate",
            u64::from(
                settings.ambient
                    && settings.solver == SolverKind::Progressive
                    && sol.status != Status::Converged,
            ),
        );
        counts.set(
            "radiosity_residual_ppm",
            (sol.residual.min(1e12) * 1e6).round() as u64,
        );
        counts.set(
            "radiosity_solve_microseconds",
            (s.seconds.solve * 1e6) as u64,
        );
    }
}

/// A solver's answer: per patch (gathering; elements gathered from it) or per element
/// (shooting to the elements).
enum Solved {
    Patches(Solution),
    Elements(super::solve::shooting::ShootingSolution),
    /// Hierarchical radiosity's leaves (elements), no unshot energy.
    Hierarchical(super::solve::shooting::ShootingSolution),
}

/// Writes one intermediate image as an sRGB PNG after the scene's overflow control.
fn write_preview(
    path: &std::path::Path,
    width: u32,
    height: u32,
    color: Vec<Vec3>,
    overflow: Option<&Overflow>,
) -> Result<(), String> {
    let mut fb = Framebuffer {
        width,
        height,
        color,
        display: Vec::new(),
    };
    let default = Overflow::default();
    apply_overflow(&fb.color, overflow.unwrap_or(&default), &mut fb.display);
    write_png(path, &fb).map_err(|e| e.to_string())
}

/// First pass, last step: replaces the world's [`Patch`] components with the new solution's
/// (one entity per patch), and closes the first pass.
pub fn publish_patches(
    mut commands: Commands,
    origin: Res<WorldOrigin>,
    world: Res<WorldBatch>,
    mut solution: ResMut<RadiositySolution>,
    old: Query<Entity, With<Patch>>,
) {
    if !solution.stale {
        return;
    }
    for e in &old {
        commands.entity(e).despawn();
    }
    let s = &*solution;
    let m = &s.mesh;
    let sol = s.solution.as_ref();
    let patches: Vec<Patch> = (0..m.patch_count())
        .map(|p| Patch {
            source: world.objects[m.patch_object(p) as usize].entity,
            area: m.patch_area[p],
            centre: m.patch_centre[p] + origin.0,
            normal: m.patch_normal[p],
            reflectance: s.patch_reflectance[p],
            emission: s.patch_emission.get(p).copied().unwrap_or_default(),
            radiosity: sol.map_or(Vec3::ZERO, |x| x.radiosity[p]),
            unshot: sol.map_or(Vec3::ZERO, |x| x.unshot[p]),
        })
        .collect();
    commands.spawn_batch(patches);
    solution.stale = false;
}

/// Returns a solved [`Solution`] of the patch system for tests and benches (no world), from
/// the dense matrix of a gathering run (`Progressive` shoots the matrix's columns here: the
/// same algebra as the pipeline's matrix-free shots).
#[must_use]
pub fn solve_with(
    s: &RadiositySolution,
    solver: SolverKind,
    stop: &Stopping,
    observe: &mut dyn FnMut(&Step),
) -> Solution {
    let eq = RadiosityEquation {
        form_factors: s.patch_matrix(),
        area: &s.mesh.patch_area,
        reflectance: &s.patch_reflectance,
        emission: &s.patch_emission,
    };
    match solver {
        SolverKind::Jacobi => solve_jacobi(&eq, stop, observe),
        SolverKind::GaussSeidel => solve_gauss_seidel(&eq, stop, observe),
        // The matrix's patches have no hierarchy: shooting its columns is the matrix-free
        // solvers' algebra.
        SolverKind::Progressive | SolverKind::Hierarchical => {
            solve_progressive(&eq, stop, 0, observe)
        }
    }
}

/// The recipe of `radiosity` for a scene with `features`.
#[must_use]
pub fn recipe(features: &SceneFeatures) -> Recipe {
    let mut r = Recipe::new(Radiosity);
    // 1. Traverse database. Emitters are patches here, not sampled area lights.
    r.add(TraverseDatabase, propagate_transforms);
    r.add(TraverseDatabase, choose_world_origin);
    r.add(TraverseDatabase, select_view);
    r.add_if(
        features.punctual_lights() > 0,
        TraverseDatabase,
        collect_lights,
        "no point, directional or Warn light in the scene",
    );
    r.leave_out(
        sample_area_lights,
        "emissive surfaces are radiosity emitters (patches with E = pi L_e); the final pass \
         samples the emitting elements themselves",
    );
    crate::zbuffer::add_tessellation(&mut r, features, false);
    // 2. Modeling transform; then the first pass, the seed's "cálculo de intensidad de vértices
    // usando el método de radiosidad" (each step a no-op unless it must rerun).
    r.add(ModelingTransform, transform_to_world);
    r.leave_out(
        build_tangent_frames,
        "radiosity is not bump-mapped: patches exchange light with their polygons' normals",
    );
    r.add(StageSystems::Radiosity, mesh_into_patches);
    r.add_run_if(
        StageSystems::Radiosity,
        compute_form_factors,
        dense_form_factors,
    );
    if features.punctual_lights() > 0 {
        r.add_run_if(
            StageSystems::Radiosity,
            shoot_punctual_lights,
            not(final_gather_on),
        );
    } else {
        r.leave_out(
            shoot_punctual_lights,
            "no punctual light to shoot onto the patches",
        );
    }
    r.add_run_if(
        StageSystems::Radiosity,
        gather_direct_light,
        final_gather_on,
    );
    r.add(StageSystems::Radiosity, receive_ambient_light);
    r.add_run_if(StageSystems::Radiosity, link_elements, hierarchical_links);
    r.add(StageSystems::Radiosity, solve_radiosity);
    r.add_run_if(StageSystems::Radiosity, subdivide_elements, subdivision_on);
    r.add_run_if(
        StageSystems::Radiosity,
        separate_direct_light,
        final_gather_on,
    );
    r.add_run_if(
        StageSystems::Radiosity,
        gather_indirect_at_vertices,
        vertex_gather_on,
    );
    r.add(StageSystems::Radiosity, publish_patches);
    // 3. Trivial accept/reject over the elements.
    let why = "the radiosity elements, not the world triangles, are drawn";
    r.add(TrivialAcceptReject, list_elements_in_view);
    r.leave_out(reject_outside_view_volume::<RADIANCE_ATTRIBUTES>, why);
    // 4. No lighting stage.
    r.leave_out(
        light_vertices,
        "radiosity: the vertex radiosities of the first pass are the shading",
    );
    // 5-7. Viewing transform, clip, divide by w.
    r.add(ViewingTransform, transform_elements_to_clip);
    r.leave_out(transform_to_clip::<RADIANCE_ATTRIBUTES>, why);
    r.add(Clip, clip_triangles::<RADIANCE_ATTRIBUTES>);
    r.add(
        DivideAndViewport,
        divide_and_map_to_viewport::<RADIANCE_ATTRIBUTES>,
    );
    // 8. Rasterize: z-buffer and radiance interpolation, the texture's detail per pixel.
    r.add_depth_cued(
        features.depth_cue,
        Rasterize,
        rasterize_radiance::<false>,
        rasterize_radiance::<true>,
    );
    // 9. Display.
    r.add(Display, apply_overflow_control);
    r
}
