//! Bicubic Bezier surfaces as world data (FvDFH 11.3.5) and their tessellation into the
//! project's meshes: per view by projected size in the z-buffer pipelines, once to a world
//! tolerance in the pipelines whose first pass is view independent (the seed: "las superficies
//! curvas deben teselarse... el proceso de teselado debe contemplar el tamaño del parche en la
//! pantalla").
//!
//! A [`BezierSurface`] entity also carries the [`Mesh`] its patches were last tessellated into
//! (so everything downstream of the modeling transform sees ordinary triangles) and the
//! [`BezierTessellation`] that says at which levels.

pub mod patch;
pub mod tessellate;
pub mod view_tessellation;
pub mod world_tessellation;

use bevy_ecs::prelude::*;
use glam::Vec3;

pub use patch::{BicubicPatch, SurfacePoint};
pub use tessellate::{MAX_LEVEL, PatchLevels, flatness_level, patch_levels, tessellate_patches};
pub use view_tessellation::tessellate_bezier_for_view;
pub use world_tessellation::tessellate_bezier_to_tolerance;

use crate::batch::WorldOrigin;
use crate::report::RenderCounts;
use crate::scene::{GlobalTransform, Mesh};

/// Bicubic Bezier patches sharing control points where they share edges: each patch is 16
/// indices into `control_points`, row-major (`patches[k][4 i + j]` is P_ij, i along u). The
/// surface's front is the side `P_u x P_v` points to. Local frame, metres.
#[derive(Component, Clone, Debug, PartialEq)]
#[require(BezierTessellation)]
pub struct BezierSurface {
    /// Control points, local frame.
    pub control_points: Vec<Vec3>,
    /// 16 indices per patch.
    pub patches: Vec<[u32; 16]>,
}

impl BezierSurface {
    /// A surface checked by [`BezierSurface::validate`].
    ///
    /// # Errors
    /// What is wrong, naming the patch, index or point.
    pub fn new(control_points: Vec<Vec3>, patches: Vec<[u32; 16]>) -> Result<Self, String> {
        // -0 + 0 is +0: one zero, so equal points have equal bits (shared edges are matched
        // and evaluated by their bits).
        let control_points = control_points.into_iter().map(|p| p + Vec3::ZERO).collect();
        let surface = Self {
            control_points,
            patches,
        };
        surface.validate()?;
        Ok(surface)
    }

    /// At least one patch, every index in range, every control point finite.
    ///
    /// # Errors
    /// What is wrong, naming the patch, index or point.
    pub fn validate(&self) -> Result<(), String> {
        if self.patches.is_empty() {
            return Err("no patches".to_owned());
        }
        if let Some((k, p)) = self
            .control_points
            .iter()
            .enumerate()
            .find(|(_, p)| !p.is_finite())
        {
            return Err(format!("control_points[{k}] = {p} is not finite"));
        }
        let n = self.control_points.len();
        for (k, patch) in self.patches.iter().enumerate() {
            if let Some(i) = patch.iter().find(|i| **i as usize >= n) {
                return Err(format!(
                    "patches[{k}] index {i} is out of range ({n} control points)"
                ));
            }
        }
        Ok(())
    }

    /// Patch `k` with its control points through `map` (e.g. into world space).
    #[must_use]
    pub fn patch_with(&self, k: usize, map: impl Fn(Vec3) -> Vec3) -> BicubicPatch {
        BicubicPatch {
            points: self.patches[k].map(|i| map(self.control_points[i as usize])),
        }
    }

    /// Every patch in the local frame.
    #[must_use]
    pub fn local_patches(&self) -> Vec<BicubicPatch> {
        (0..self.patches.len())
            .map(|k| self.patch_with(k, |p| p))
            .collect()
    }

    /// Every patch in world space relative to `origin`, through `global`.
    #[must_use]
    pub fn world_patches(
        &self,
        origin: &WorldOrigin,
        global: &GlobalTransform,
    ) -> Vec<BicubicPatch> {
        (0..self.patches.len())
            .map(|k| self.patch_with(k, |p| origin.transform_point(global, p)))
            .collect()
    }

    /// The surface tessellated in its local frame with every control curve's chord error
    /// within `tolerance` metres of that frame: the mesh it is spawned with, before a pipeline
    /// tessellates it for its own needs.
    #[must_use]
    pub fn tessellate_local(&self, tolerance: f32) -> crate::scene::MeshData {
        let patches = self.local_patches();
        let levels: Vec<PatchLevels> = patches
            .iter()
            .map(|p| patch_levels(p, &|b| flatness_level(b, tolerance)))
            .collect();
        tessellate_patches(&patches, &levels)
    }

    /// The largest extent of the control points' bounding box, local frame.
    #[must_use]
    pub fn size(&self) -> f32 {
        let (lo, hi) = self
            .control_points
            .iter()
            .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| {
                (lo.min(*p), hi.max(*p))
            });
        (hi - lo).max_element().max(0.0)
    }

    /// The components of a surface entity: its mesh tessellated to a thousandth of its size
    /// (until a pipeline tessellates it) and the surface (which brings an empty
    /// [`BezierTessellation`]).
    #[must_use]
    pub fn bundle(self) -> (Mesh, BezierSurface) {
        let mesh = Mesh::new(self.tessellate_local(1e-3 * self.size()));
        (mesh, self)
    }
}

/// How a pipeline tessellated a surface.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum TessellationMode {
    /// Not yet by a pipeline (the mesh it was spawned with).
    #[default]
    Spawned,
    /// Once, to a chord error in metres (raytrace, bsp-phong, radiosity).
    World {
        /// The chord tolerance, metres.
        tolerance: f32,
    },
    /// For a view, to a chord error in pixels (the z-buffer pipelines).
    View {
        /// The chord tolerance, pixels.
        pixels: f32,
    },
}

/// The levels a surface's mesh was last tessellated at (one [`PatchLevels`] per patch), so a
/// new view can tell whether its projected size changed enough to tessellate again.
#[derive(Component, Clone, Debug, Default, PartialEq)]
pub struct BezierTessellation {
    /// How.
    pub mode: TessellationMode,
    /// Levels per patch (empty before the first tessellation).
    pub levels: Vec<PatchLevels>,
}

impl BezierTessellation {
    /// The most segments along any patch side.
    #[must_use]
    pub fn max_level(&self) -> u32 {
        self.levels
            .iter()
            .map(|l| l.n_u.max(l.n_v))
            .max()
            .unwrap_or(0)
    }
}

/// What a tessellation system did this frame, summed over the surfaces.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct TessellationCounts {
    pub triangles: u64,
    pub retessellated: u64,
    pub max_level: u32,
}

impl TessellationCounts {
    /// Adds one surface's mesh and levels.
    pub fn add(&mut self, mesh: &Mesh, tessellation: &BezierTessellation) {
        self.triangles += mesh.0.triangle_count() as u64;
        self.max_level = self.max_level.max(tessellation.max_level());
    }

    /// `bezier_triangles`, `bezier_retessellated`, `bezier_max_level`.
    pub fn record(&self, counts: &mut RenderCounts) {
        counts.set("bezier_triangles", self.triangles);
        counts.set("bezier_retessellated", self.retessellated);
        counts.set("bezier_max_level", u64::from(self.max_level));
    }
}

/// Tessellation tolerances (`--set tessellation_pixels=P`, `--set tessellation_tolerance=M`).
#[derive(Resource, Clone, Copy, Debug, PartialEq)]
pub struct TessellationTolerance {
    /// Largest chord error on screen, pixels (z-buffer pipelines). Default 0.5.
    pub pixels: f32,
    /// Largest chord error in metres for the view-independent pipelines; `None` is a
    /// thousandth of each surface's world-space size.
    pub world: Option<f32>,
}

impl Default for TessellationTolerance {
    fn default() -> Self {
        Self {
            pixels: 0.5,
            world: None,
        }
    }
}

/// A new tessellation is made when some level would change by more than this factor and by
/// more than one segment: the chord error then stays within `RETESSELLATE_RATIO^2` of the
/// tolerance between updates (within 4x on curves flat enough for one or two segments), and a
/// view that moves by a few percent keeps its mesh.
pub const RETESSELLATE_RATIO: f32 = 1.25;

/// Whether `new` differs from `old` by more than [`RETESSELLATE_RATIO`] and more than one
/// segment in some level (or in the number of patches).
#[must_use]
pub fn changed_enough(old: &[PatchLevels], new: &[PatchLevels]) -> bool {
    let far = |a: u32, b: u32| {
        let (a, b) = (a as f32, b as f32);
        (a - b).abs() > 1.0 && (a > b * RETESSELLATE_RATIO || b > a * RETESSELLATE_RATIO)
    };
    old.len() != new.len()
        || old.iter().zip(new).any(|(o, n)| {
            o.edges.iter().zip(&n.edges).any(|(a, b)| far(*a, *b))
                || far(o.n_u, n.n_u)
                || far(o.n_v, n.n_v)
        })
}
