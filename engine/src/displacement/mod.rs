//! Displacement maps (FvDFH 16.3.3, "Other approaches"; Cook 1984): unlike Blinn's bumps, which
//! only tilt the shading normal, a displacement map moves the surface itself along its normal,
//! so silhouettes, shadows and the depth test see the relief.
//!
//! A [`Displacement`] on a mesh entity (from `extras.foley.displacement` on its material)
//! moves every vertex of the mesh, after any tessellation (Bezier surfaces are displaced each time
//! they are re-tessellated), by D = `scale` x the map's red channel along the vertex normal,
//! optionally after `subdivide` levels of midpoint subdivision so a coarse mesh can carry the
//! map's detail. The normals are then recomputed from the displaced surface
//! ([`displace::displaced_mesh`]).

pub mod displace;
pub mod subdivide;

use std::sync::Arc;

use bevy_ecs::prelude::*;

pub use displace::displaced_mesh;
pub use subdivide::subdivide;

use crate::report::RenderCounts;
use crate::scene::{Mesh, MeshData};
use crate::texture::TextureMap;

/// Most midpoint subdivision levels (each multiplies the triangle count by 4).
pub const MAX_SUBDIVIDE: u32 = 6;

/// Most triangles a displaced mesh may have after subdivision: the levels are lowered to stay
/// under it (16.7 M triangles, about 1 GB of vertex data).
pub const MAX_DISPLACED_TRIANGLES: usize = 1 << 24;

/// A displacement map on a mesh entity: D = `scale` x the red channel, in the mesh's own units,
/// along the vertex normal.
#[derive(Component, Clone, Debug, PartialEq)]
#[require(UndisplacedMesh)]
pub struct Displacement {
    /// The height texture (linear), with its sampler and coordinate set.
    pub map: TextureMap,
    /// Units of the mesh's local frame per unit texel value (finite; negative digs in).
    pub scale: f32,
    /// Midpoint subdivision levels before displacing, 0 to [`MAX_SUBDIVIDE`].
    pub subdivide: u32,
}

impl Displacement {
    /// The subdivision levels `mesh` gets: `subdivide`, lowered until the result has at most
    /// [`MAX_DISPLACED_TRIANGLES`].
    #[must_use]
    pub fn levels_for(&self, triangles: usize) -> u32 {
        let mut levels = self.subdivide.min(MAX_SUBDIVIDE);
        while levels > 0 && triangles.saturating_mul(1 << (2 * levels)) > MAX_DISPLACED_TRIANGLES {
            levels -= 1;
        }
        levels
    }
}

/// The mesh before displacement (the file's, or the latest tessellation) and the one made from
/// it. Added with [`Displacement`]; filled by [`displace_surfaces`].
#[derive(Component, Clone, Debug, Default)]
pub struct UndisplacedMesh {
    /// The source mesh, once seen.
    pub source: Option<Arc<MeshData>>,
    /// The displaced mesh last written to [`Mesh`]: a `Mesh` that is not this one is new input.
    pub displaced: Option<Arc<MeshData>>,
}

/// Displaces every mesh entity with a [`Displacement`] whose map or mesh changed; a mesh
/// written by anything else since (a re-tessellation, the game) is taken as the new source.
/// Counts: `displaced_meshes` (displaced this run), `displaced_triangles` (all displaced meshes).
pub fn displace_surfaces(
    mut counts: ResMut<RenderCounts>,
    mut surfaces: Query<(Ref<Displacement>, &mut UndisplacedMesh, &mut Mesh)>,
) {
    let (mut redone, mut triangles) = (0u64, 0u64);
    for (displacement, mut state, mut mesh) in &mut surfaces {
        let ours = state
            .displaced
            .as_ref()
            .is_some_and(|d| Arc::ptr_eq(d, &mesh.0));
        if !ours {
            state.source = Some(Arc::clone(&mesh.0));
        }
        if !ours || displacement.is_changed() {
            let source = state
                .source
                .as_ref()
                .expect("set above or on an earlier run");
            let out = Arc::new(displaced_mesh(source, &displacement));
            state.displaced = Some(Arc::clone(&out));
            *mesh = Mesh(out);
            redone += 1;
        }
        triangles += mesh.0.triangle_count() as u64;
    }
    counts.set("displaced_meshes", redone);
    counts.set("displaced_triangles", triangles);
}
