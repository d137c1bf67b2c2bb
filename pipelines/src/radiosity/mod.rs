//! The two-pass radiosity pipeline (FvDFH 16.13, Cohen and Greenberg 1985, Cohen et al. 1988):
//! meshing, form factors, solve (view-independent), then z-buffer + Gouraud display.
//!
//! First pass, rerun only when geometry, a material, a punctual light or a setting changed:
//! [`meshing`] cuts the surfaces into patches and elements, [`hemicube`] or [`ray_cast`] fills
//! the element-to-patch form factors ([`matrix`] checks their rows), [`punctual`] shoots the
//! punctual lights onto the patches, [`solve`] solves `B = E + rho F B` (Jacobi, Gauss-Seidel or
//! progressive refinement) and [`vertex_radiosity`] makes Gouraud's vertex values. Second pass,
//! per view ([`display`]): the elements' triangles through the z-buffer with the radiance
//! `L = B / pi` interpolated, no lighting stage. [`recipe`] assembles both.

pub mod ambient;
pub mod detail_cover;
pub mod discontinuity;
pub mod display;
pub mod edge_angle;
pub mod final_gather;
pub mod form_factor;
pub mod hemicube;
pub mod hemicube_cull;
pub mod hierarchy;
pub mod links;
pub mod matrix;
pub mod meshing;
pub mod openings;
pub mod punctual;
pub mod ray_cast;
pub mod recipe;
pub mod shot_rows;
pub mod solve;
pub mod solver_choice;
pub mod subdivision;
pub mod texture;
pub mod vertex_gather;
pub mod vertex_radiosity;

use std::collections::BTreeMap;

use bevy_ecs::prelude::*;
use bevy_ecs::system::RunSystemOnce;
use foley_engine::features::SceneFeatures;
use foley_engine::lighting::LightSource;
use foley_engine::memory::MemoryLimit;
use foley_engine::recipe::Recipe;
use foley_engine::scene::{GlobalTransform, Material, Mesh, RenderSettings, propagate_transforms};
use glam::Vec3;

use crate::{PipelineError, parse_setting};

pub use self::solver_choice::{
    DENSE_ENTRIES, HIERARCHICAL_BYTES_PER_ELEMENT, MAX_ELEMENTS, fit_solver, memory_estimate,
};

use self::matrix::{FormFactorMatrix, RowChecks};
use self::meshing::PatchMesh;
use self::solve::Solution;
use self::vertex_radiosity::VertexNeighbourhood;

/// The `--set` keys of `radiosity`.
pub const SETTING_KEYS: &[&str] = &[
    "patch_size",
    "element_size",
    "form_factor",
    "hemicube_resolution",
    "ray_samples",
    "solver",
    "link_epsilon",
    "link_rays",
    "tolerance",
    "max_iterations",
    "ambient",
    "crease_angle",
    "progressive_images",
    "final_gather",
    "sight_classes",
    "shadow_samples",
    "vertex_gather",
    "vertex_gather_inset",
    "subdivision",
    "subdivision_tolerance",
    "subdivision_levels",
];

/// How form factors are computed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FormFactorMethod {
    /// `hemicube`: patch ids z-buffered onto a hemicube at each element.
    Hemicube,
    /// `raycast`: the analytic point-to-polygon factor with ray-cast visibility.
    RayCast,
}

/// Which solver.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SolverKind {
    /// `jacobi`.
    Jacobi,
    /// `gauss-seidel`.
    GaussSeidel,
    /// `progressive`: shooting, with the ambient term for intermediate images.
    Progressive,
    /// `hierarchical`: links between the nodes of a quadtree per polygon (Hanrahan, Salzman
    /// and Aupperle 1991), gathered and pushed-pulled.
    Hierarchical,
}

impl SolverKind {
    /// The `--set solver=` name.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Jacobi => "jacobi",
            Self::GaussSeidel => "gauss-seidel",
            Self::Progressive => "progressive",
            Self::Hierarchical => "hierarchical",
        }
    }
}

/// The settings of `radiosity` (`--set KEY=VALUE`; README lists them).
#[derive(Resource, Clone, Debug, PartialEq)]
pub struct RadiositySettings {
    /// `patch_size`: longest patch edge, metres (> 0). Default 0.2.
    pub patch_size: f32,
    /// `element_size`: longest element edge, metres; at most the patch size. Default: the
    /// patch size (one element per patch).
    pub element_size: Option<f32>,
    /// `form_factor`: `hemicube` (default) or `raycast`.
    pub form_factor: FormFactorMethod,
    /// `hemicube_resolution`: cells across the top face, even, 8..=1024. Default 64.
    pub hemicube_resolution: u32,
    /// `ray_samples`: points per receiving element for `raycast`, 1..=1024. Default 4.
    pub ray_samples: u32,
    /// `solver`: `gauss-seidel` (default; `progressive` with `--progressive`), `jacobi`,
    /// `progressive`, `hierarchical`.
    pub solver: SolverKind,
    /// The solver is the default's to pick (no `solver` key, no `--progressive`): Gauss-Seidel
    /// or hierarchical radiosity by the mesh's size ([`solver_choice::default_solver`]),
    /// decided again each time the surfaces are meshed. False keeps `solver` as it is.
    pub solver_auto: bool,
    /// `link_epsilon`: hierarchical radiosity's refinement threshold on the unoccluded form
    /// factor's estimate, (0, 1). Default [`DEFAULT_LINK_EPSILON`].
    pub link_epsilon: f32,
    /// `link_rays`: receiving points and visibility rays per hierarchical link, 1..=64.
    /// Default 4.
    pub link_rays: u32,
    /// `tolerance`: relative residual to stop at, (0, 1). Default 1e-3.
    pub tolerance: f64,
    /// `max_iterations`: sweeps (shots for progressive). Default 1000 sweeps, or 100 shots per
    /// patch.
    pub max_iterations: Option<u64>,
    /// `ambient`: `on`/`off`, progressive refinement's ambient term in intermediate images.
    pub ambient: bool,
    /// `crease_angle`: degrees; vertex radiosities are never averaged across a sharper turn.
    /// Default 30.
    pub crease_angle_deg: f32,
    /// `progressive_images`: a directory to write the intermediate images to
    /// (`iteration_000001.png`, ...; sRGB after the scene's overflow control): progressive
    /// refinement's previews at shots 1, 2, 4, ... and every n/4 shots (with the ambient term
    /// unless `ambient=off`), or a gathering solver's image after sweeps 0..16 and at powers of
    /// two. Created if missing. Default: none.
    pub progressive_images: Option<std::path::PathBuf>,
    /// `final_gather`: `on`/`off` (default off). On: the direct light from the emitters and
    /// punctual lights is computed per pixel in the display ([`final_gather`]), and the first
    /// pass solves only for the light after its first bounce.
    pub final_gather: bool,
    /// `sight_classes`: `on`/`off` (default off). On, with the final pass: a pixel whose
    /// display triangle's three vertices all say their elements saw every emitter wholly (or
    /// not at all) at the first pass's sample points and corners casts no shadow rays. Faster
    /// (only penumbrae cast rays) but not conservative: an occluder or a slit smaller than the
    /// spacing of those points is missed, so it is off unless asked for.
    pub sight_classes: bool,
    /// `shadow_samples`: with the final pass, the shadow rays per pixel per emitter, shared
    /// out over the pixel's image samples, 1..=4096 (default [`final_gather::SAMPLES_PER_PIXEL`]);
    /// exactly that many when spp is at most it, else spp / d times as many, d the largest
    /// divisor of spp up to it (the pattern's subsets are taken equally often).
    /// With `sight_classes=on` only the pixels not known wholly lit or hidden (the penumbrae)
    /// cast them, so raising it costs only there.
    pub shadow_samples: u32,
    /// `vertex_gather`: `off` (default), `boundary` or `all`. With the final pass: the display
    /// vertices on a surface's boundary (where the chapter extrapolates), or all of them, have
    /// their indirect light gathered at the vertex by a hemicube over it ([`vertex_gather`])
    /// instead of averaged and extrapolated from their elements.
    pub vertex_gather: vertex_gather::VertexGather,
    /// `vertex_gather_inset`: where a vertex gathers, as a share of the way from it to the
    /// centroid of its elements, (0, 1]. Default [`vertex_gather::DEFAULT_INSET`].
    pub vertex_gather_inset: f32,
    /// `subdivision`: `on`/`off` (default off). On: after the first solve, the elements whose
    /// shown radiosity differs from their display vertices' by more than
    /// `subdivision_tolerance` times the scene's mean are split in four, their radiosity
    /// gathered from the patches' ([`subdivision`], Cohen et al. 1986), up to
    /// `subdivision_levels` times.
    pub subdivision: bool,
    /// `subdivision_tolerance`: the largest difference between an element's radiosity and its
    /// corners' left unsplit, as a share of the mean radiosity of the non-emitting elements,
    /// (0, 10]. Default [`DEFAULT_SUBDIVISION_TOLERANCE`].
    pub subdivision_tolerance: f32,
    /// `subdivision_levels`: how many times an element may be split, 1..=6. Default 2.
    pub subdivision_levels: u32,
}

/// `subdivision_tolerance`'s default.
pub const DEFAULT_SUBDIVISION_TOLERANCE: f32 = 0.1;

impl Default for RadiositySettings {
    fn default() -> Self {
        Self {
            patch_size: 0.2,
            element_size: None,
            form_factor: FormFactorMethod::Hemicube,
            hemicube_resolution: 64,
            ray_samples: 4,
            solver: SolverKind::GaussSeidel,
            solver_auto: false,
            link_epsilon: DEFAULT_LINK_EPSILON,
            link_rays: 4,
            tolerance: 1e-3,
            max_iterations: None,
            ambient: true,
            crease_angle_deg: 30.0,
            progressive_images: None,
            final_gather: false,
            sight_classes: false,
            shadow_samples: final_gather::SAMPLES_PER_PIXEL,
            vertex_gather: vertex_gather::VertexGather::Off,
            vertex_gather_inset: vertex_gather::DEFAULT_INSET,
            subdivision: false,
            subdivision_tolerance: DEFAULT_SUBDIVISION_TOLERANCE,
            subdivision_levels: 2,
        }
    }
}

impl RadiositySettings {
    /// The `--set` key that sets [`Self::element_size`]: what a refusal of the mesh's size
    /// names.
    #[must_use]
    pub fn size_key(&self) -> &'static str {
        if self.element_size.is_some() {
            "element_size"
        } else {
            "patch_size"
        }
    }

    /// The element size in effect.
    #[must_use]
    pub fn element_size(&self) -> f32 {
        self.element_size
            .unwrap_or(self.patch_size)
            .min(self.patch_size)
    }

    /// Whether the solver needs the dense form-factor matrix (Jacobi, Gauss-Seidel); progressive
    /// refinement computes one row per shot, hierarchical radiosity keeps links.
    #[must_use]
    pub fn dense(&self) -> bool {
        matches!(self.solver, SolverKind::Jacobi | SolverKind::GaussSeidel)
    }

    /// The iteration cap for `patches` patches.
    #[must_use]
    pub fn iteration_cap(&self, patches: usize) -> u64 {
        self.max_iterations.unwrap_or(match self.solver {
            SolverKind::Progressive => 100 * patches.max(1) as u64,
            _ => 1000,
        })
    }

    /// Reads the `--set` keys (absent keys keep their defaults; `progressive` picks the
    /// progressive solver unless `solver` is given).
    pub fn from_settings(
        settings: &BTreeMap<String, String>,
        progressive: bool,
    ) -> Result<Self, PipelineError> {
        let d = Self::default();
        let positive = |x: &f32| x.is_finite() && *x > 0.0 && *x < 1e6;
        let patch_size = parse_setting(
            settings,
            "patch_size",
            d.patch_size,
            positive,
            "a size in metres in (0, 1e6)",
        )?;
        let element_size = match settings.get("element_size") {
            None => None,
            Some(_) => Some(parse_setting(
                settings,
                "element_size",
                patch_size,
                |x: &f32| positive(x) && *x <= patch_size,
                "a size in metres in (0, 1e6), at most patch_size",
            )?),
        };
        let form_factor = match settings.get("form_factor").map(String::as_str) {
            None | Some("hemicube") => FormFactorMethod::Hemicube,
            Some("raycast" | "ray-cast") => FormFactorMethod::RayCast,
            Some(v) => {
                return Err(PipelineError::setting(
                    "form_factor",
                    v,
                    "expected hemicube or raycast",
                ));
            }
        };
        let hemicube_resolution = parse_setting(
            settings,
            "hemicube_resolution",
            d.hemicube_resolution,
            |r: &u32| (8..=1024).contains(r) && r.is_multiple_of(2),
            "an even number of cells in 8..=1024",
        )?;
        let ray_samples = parse_setting(
            settings,
            "ray_samples",
            d.ray_samples,
            |s: &u32| (1..=1024).contains(s),
            "a number of samples in 1..=1024",
        )?;
        let solver = match settings.get("solver").map(String::as_str) {
            None if progressive => SolverKind::Progressive,
            None | Some("gauss-seidel" | "gauss_seidel" | "gs") => SolverKind::GaussSeidel,
            Some("jacobi") => SolverKind::Jacobi,
            Some("progressive") => SolverKind::Progressive,
            Some("hierarchical") => SolverKind::Hierarchical,
            Some(v) => {
                return Err(PipelineError::setting(
                    "solver",
                    v,
                    "expected jacobi, gauss-seidel, progressive or hierarchical",
                ));
            }
        };
        let link_epsilon = parse_setting(
            settings,
            "link_epsilon",
            d.link_epsilon,
            |e: &f32| e.is_finite() && *e > 0.0 && *e < 1.0,
            "a form factor in (0, 1)",
        )?;
        let link_rays = parse_setting(
            settings,
            "link_rays",
            d.link_rays,
            |r: &u32| (1..=64).contains(r),
            "a number of rays in 1..=64",
        )?;
        let tolerance = parse_setting(
            settings,
            "tolerance",
            d.tolerance,
            |t: &f64| t.is_finite() && *t > 0.0 && *t < 1.0,
            "a relative residual in (0, 1)",
        )?;
        let max_iterations = match settings.get("max_iterations") {
            None => None,
            Some(_) => Some(parse_setting(
                settings,
                "max_iterations",
                0u64,
                |n: &u64| (1..=100_000_000).contains(n),
                "a count in 1..=100000000",
            )?),
        };
        let ambient = match settings.get("ambient").map(String::as_str) {
            None | Some("on" | "true" | "1") => true,
            Some("off" | "false" | "0") => false,
            Some(v) => return Err(PipelineError::setting("ambient", v, "expected on or off")),
        };
        let crease_angle_deg = parse_setting(
            settings,
            "crease_angle",
            d.crease_angle_deg,
            |a: &f32| a.is_finite() && (0.0..=180.0).contains(a),
            "degrees in [0, 180]",
        )?;
        let progressive_images = match settings.get("progressive_images") {
            None => None,
            Some(dir) if dir.is_empty() => {
                return Err(PipelineError::setting(
                    "progressive_images",
                    dir,
                    "expected a directory to write the intermediate images to",
                ));
            }
            Some(dir) => Some(std::path::PathBuf::from(dir)),
        };
        let final_gather = off_or_on(settings, "final_gather")?;
        let sight_classes = off_or_on(settings, "sight_classes")?;
        let shadow_samples = parse_setting(
            settings,
            "shadow_samples",
            d.shadow_samples,
            |n: &u32| (1..=4096).contains(n),
            "a number of shadow rays per pixel in 1..=4096",
        )?;
        let subdivision = off_or_on(settings, "subdivision")?;
        let vertex_gather = match settings.get("vertex_gather").map(String::as_str) {
            None | Some("off") => vertex_gather::VertexGather::Off,
            Some("boundary") => vertex_gather::VertexGather::Boundary,
            Some("all") => vertex_gather::VertexGather::All,
            Some(v) => {
                return Err(PipelineError::setting(
                    "vertex_gather",
                    v,
                    "expected off, boundary or all",
                ));
            }
        };
        let vertex_gather_inset = parse_setting(
            settings,
            "vertex_gather_inset",
            d.vertex_gather_inset,
            |t: &f32| t.is_finite() && *t > 0.0 && *t <= 1.0,
            "a share of the way to the elements' centroid in (0, 1]",
        )?;
        let subdivision_tolerance = parse_setting(
            settings,
            "subdivision_tolerance",
            d.subdivision_tolerance,
            |t: &f32| t.is_finite() && *t > 0.0 && *t <= 10.0,
            "a share of the mean radiosity in (0, 10]",
        )?;
        let subdivision_levels = parse_setting(
            settings,
            "subdivision_levels",
            d.subdivision_levels,
            |n: &u32| (1..=6).contains(n),
            "a number of levels in 1..=6",
        )?;
        Ok(Self {
            subdivision,
            subdivision_tolerance,
            subdivision_levels,
            final_gather,
            sight_classes,
            shadow_samples,
            vertex_gather,
            vertex_gather_inset,
            progressive_images,
            patch_size,
            element_size,
            form_factor,
            hemicube_resolution,
            ray_samples,
            solver,
            solver_auto: !settings.contains_key("solver") && !progressive,
            link_epsilon,
            link_rays,
            tolerance,
            max_iterations,
            ambient,
            crease_angle_deg,
        })
    }
}

/// An `on`/`off` setting that is off when absent.
fn off_or_on(settings: &BTreeMap<String, String>, name: &str) -> Result<bool, PipelineError> {
    match settings.get(name).map(String::as_str) {
        None | Some("off") => Ok(false),
        Some("on") => Ok(true),
        Some(v) => Err(PipelineError::setting(name, v, "expected on or off")),
    }
}

/// What the first pass depends on besides the world batch (geometry and materials, followed by
/// bevy's change detection): it reruns when any of it changes, compared by value.
#[derive(Clone, Debug, PartialEq)]
pub struct FirstPassKey {
    /// The settings.
    pub settings: RadiositySettings,
    /// The punctual lights, in world space.
    pub lights: Vec<LightSource>,
    /// The ambient `I_a` (the open environment's radiance, [`ambient`]).
    pub ambient: Vec3,
}

/// Seconds spent in each step of the last first pass.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FirstPassSeconds {
    /// Meshing.
    pub meshing: f64,
    /// Form factors (and their checks).
    pub form_factors: f64,
    /// Punctual lights.
    pub lights: f64,
    /// Solve.
    pub solve: f64,
    /// Adaptive subdivision.
    pub subdivision: f64,
    /// The indirect light gathered at the vertices.
    pub vertex_gather: f64,
    /// Its gather points (hemicubes).
    pub vertex_gather_points: u64,
}

/// The radiosity solution, the first pass's cache (DESIGN 3: `RadiositySolution`).
#[derive(Resource, Clone, Debug, Default)]
pub struct RadiositySolution {
    /// What the cached solution was made from; `None` before the first run.
    pub key: Option<FirstPassKey>,
    /// The first pass is running this frame (set by meshing, cleared when patches are out).
    pub stale: bool,
    /// First passes run so far.
    pub runs: u64,
    /// Patches and elements.
    pub mesh: PatchMesh,
    /// Vertex-to-element incidence for the vertex radiosities.
    pub around: VertexNeighbourhood,
    /// Element-to-patch form factors `F_ej` of the uniform cut's elements: after adaptive
    /// subdivision its rows are still those (`mesh.refinement.meshed` of them, numbered as
    /// before the split), not the pieces'.
    pub element_form_factors: FormFactorMatrix,
    /// Patch-to-patch form factors, when elements are finer than patches (else the element
    /// matrix is the patch matrix).
    pub patch_form_factors: Option<FormFactorMatrix>,
    /// The row checks of the patch matrix.
    pub checks: RowChecks,
    /// rho per patch (the area-weighted mean of its elements').
    pub patch_reflectance: Vec<Vec3>,
    /// rho per element, with the base colour texture's mean over it and the vertex colour
    /// ([`texture::element_detail`]), mixed with the detail polygons covering it
    /// ([`detail_cover`]).
    pub element_reflectance: Vec<Vec3>,
    /// uv sets 0 and 1 at each display vertex.
    pub vertex_uv: Vec<[glam::Vec2; 2]>,
    /// The base colour texture's mean at each display vertex (one without a texture), from
    /// the elements' as the vertex radiosities are: the display divides by it.
    pub vertex_texture: Vec<Vec3>,
    /// Why the first pass refused the scene (an element with rho > 1 from its texture); the
    /// render returns it as an error.
    pub refused: Option<String>,
    /// E per element (with the punctual lights' reflected direct light).
    pub element_emission: Vec<Vec3>,
    /// E per patch (area-weighted from its elements).
    pub patch_emission: Vec<Vec3>,
    /// Hierarchical radiosity's quadtrees (empty for the other solvers), over the uniform
    /// cut's elements (as `element_form_factors` after subdivision).
    pub hierarchy: hierarchy::ElementHierarchy,
    /// Hierarchical radiosity's links (empty for the other solvers), between the uniform cut's
    /// elements and their quadtree nodes.
    pub links: links::Links,
    /// The patch solution.
    pub solution: Option<Solution>,
    /// B per element (gathered from the patch solution).
    pub element_radiosity: Vec<Vec3>,
    /// Radiance `L = B / pi` at every display vertex.
    pub vertex_radiance: Vec<Vec3>,
    /// Timings.
    pub seconds: FirstPassSeconds,
}

impl RadiositySolution {
    /// The patch-to-patch matrix.
    #[must_use]
    pub fn patch_matrix(&self) -> &FormFactorMatrix {
        self.patch_form_factors
            .as_ref()
            .unwrap_or(&self.element_form_factors)
    }
}

/// Reads the `--set` keys of `radiosity` into [`RadiositySettings`], and refuses what the
/// first pass cannot solve: a material with `rho = pi k_d O_d > 1` (it would create energy),
/// or a patch size whose dense form factors would not fit the [`MemoryLimit`].
pub fn configure(
    world: &mut World,
    settings: &BTreeMap<String, String>,
) -> Result<(), PipelineError> {
    let progressive = world
        .get_resource::<RenderSettings>()
        .is_some_and(|s| s.progressive);
    let s = RadiositySettings::from_settings(settings, progressive)?;
    // 0 <= rho <= 1 in every channel, with the material named.
    let mut query = world.query::<&Material>();
    for material in query.iter(world) {
        // A textured material's rho is the texture's mean per element, checked when the
        // elements exist ([`texture::element_detail`]).
        if material.textures.base_color.is_some() {
            continue;
        }
        let rho = material.reflectance();
        // rho = 1 (glTF's default white) is accepted: an open scene converges with it, and a
        // closed one that does not is reported after the solve.
        if !(rho.is_finite() && rho.max_element() <= 1.0 && rho.min_element() >= 0.0) {
            let name = if material.name.is_empty() {
                "(unnamed)"
            } else {
                material.name.as_str()
            };
            return Err(PipelineError::Scene(format!(
                "material {name:?}: rho = pi k_d O_d = ({:.4}, {:.4}, {:.4}); radiosity needs \
                 0 <= rho <= 1 in every channel (rho > 1 would create energy)",
                rho.x, rho.y, rho.z
            )));
        }
    }
    // The element and patch counts, estimated from the surface area in world units: the
    // hierarchy is walked first (configure runs before the schedule's own traversal), and the
    // area is summed in f64 so coordinates near 1e10 m cannot overflow it to infinity.
    if let Err(e) = world.run_system_once(propagate_transforms) {
        return Err(PipelineError::Scene(format!(
            "cannot walk the node hierarchy: {e}"
        )));
    }
    let mut query = world.query::<(&Mesh, &GlobalTransform)>();
    let triangles: usize = query
        .iter(world)
        .map(|(mesh, _)| mesh.0.triangle_count())
        .sum();
    let area: f64 = query
        .iter(world)
        .map(|(mesh, global)| {
            let m = glam::Mat3::from(global.0.matrix3).as_dmat3();
            (0..mesh.0.triangle_count())
                .map(|t| {
                    let [a, b, c] = mesh.0.triangle(t).map(|p| m * p.as_dvec3());
                    0.5 * (b - a).cross(c - a).length()
                })
                .sum::<f64>()
        })
        .sum();
    // Every polygon (a triangle, or two merged into a quad) is at least one element.
    let polygons = 0.5 * triangles as f64;
    let elements = (area / f64::from(s.element_size()).powi(2)).max(polygons);
    let patches = (area / f64::from(s.patch_size).powi(2)).max(polygons);
    let limit = world
        .get_resource::<MemoryLimit>()
        .copied()
        .unwrap_or_else(MemoryLimit::detect);
    let mut s = s;
    // A first check on the estimate, before anything is meshed; `mesh_into_patches` checks
    // again on the mesh's own counts.
    let what = format!(
        "the scene's {area:.3e} m^2 in about {elements:.0} elements and {patches:.0} patches"
    );
    // Past the polygons' floor, no size makes fewer elements.
    let hint = if polygons >= area / f64::from(s.element_size()).powi(2) {
        format!("no size makes fewer elements than the scene's {triangles} triangles give")
    } else {
        "use a larger size".to_owned()
    };
    if let Err(message) = fit_solver(&mut s, elements, patches, &limit, &what, &hint) {
        return Err(PipelineError::setting(
            s.size_key(),
            &s.element_size().to_string(),
            message,
        ));
    }
    if let Some(dir) = &s.progressive_images {
        std::fs::create_dir_all(dir).map_err(|e| {
            PipelineError::setting(
                "progressive_images",
                &dir.display().to_string(),
                format!("cannot create the directory: {e}"),
            )
        })?;
    }
    world.insert_resource(s);
    Ok(())
}

/// Hierarchical radiosity's default `link_epsilon`.
pub const DEFAULT_LINK_EPSILON: f32 = 0.003;

/// Inserts the resources of `radiosity`.
pub fn prepare_world(world: &mut World) {
    world.init_resource::<RadiositySettings>();
    world.init_resource::<RadiositySolution>();
    world.init_resource::<final_gather::FinalGather>();
    world
        .init_resource::<foley_engine::raster::stages::ViewBatch<{ display::RADIANCE_ATTRIBUTES }>>(
        );
}

/// The schedule of `radiosity`.
pub fn recipe(features: &SceneFeatures) -> Result<Recipe, PipelineError> {
    Ok(recipe::recipe(features))
}
