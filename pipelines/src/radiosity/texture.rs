//! Radiosity with texture (FvDFH 16.3 with 16.13; issue 11, item 8). A patch exchanges light
//! with one reflectance, so a texture enters the first pass as its mean over each element:
//! `rho_e = pi k_d O_d c_e T_e`, with `c_e` the vertex colour and `T_e` the base colour texture
//! filtered over the element's footprint in texture space (the mip level of the element's size
//! in texels, [`sample_footprint`](foley_engine::texture::sample_footprint)). The second pass
//! gives the detail back per pixel: the display interpolates `L / T` and multiplies by the
//! texture at the pixel, so under uniform light a pixel shows `T(uv)` times the element's
//! light ([`super::display`]).
//!
//! Texture coordinates and colours at the display vertices come from the world triangle each
//! polygon was made from (barycentric, extended over the polygon's plane: exact for the quads
//! merged from two triangles whose uv map is affine, as modelled quads' are).

use foley_engine::batch::WorldBatch;
use foley_engine::texture::{Footprint, TextureFilter};
use glam::{Vec2, Vec3};

use super::meshing::{NO_CORNER, PatchMesh};

/// What the texture adds to the meshed scene: per display vertex, both uv sets and the vertex
/// colour; per element, the base colour texture's mean and the reflectance `rho_e`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ElementDetail {
    /// uv sets 0 and 1 at each display vertex.
    pub vertex_uv: Vec<[Vec2; 2]>,
    /// Base colour texture mean over each element (one where there is no texture).
    pub element_texture: Vec<Vec3>,
    /// `rho_e = pi k_d O_d c_e T_e` per element.
    pub element_reflectance: Vec<Vec3>,
}

/// The footprint of an element (its corners' uv) in texture space: centre and the two sides.
fn element_footprint(uv: &[Vec2]) -> Footprint {
    if uv.len() == 4 {
        Footprint {
            uv: 0.25 * (uv[0] + uv[1] + uv[2] + uv[3]),
            ddx: 0.5 * ((uv[1] - uv[0]) + (uv[2] - uv[3])),
            ddy: 0.5 * ((uv[3] - uv[0]) + (uv[2] - uv[1])),
        }
    } else {
        Footprint {
            uv: (uv[0] + uv[1] + uv[2]) / 3.0,
            ddx: uv[1] - uv[0],
            ddy: uv[2] - uv[0],
        }
    }
}

/// Each element's mean texture reflectance and the display vertices' uv, from `world`'s
/// materials, uv sets and vertex colours. The mean is always the anisotropic filter's over the
/// element's footprint (it must not follow `--set texture_filter`, which is about pixels).
/// Refuses an element with `rho_e` outside [0, 1] in a channel (it would create energy),
/// naming the material and its texture.
pub fn element_detail(world: &WorldBatch, mesh: &PatchMesh) -> Result<ElementDetail, String> {
    let mut colour = Vec::with_capacity(mesh.positions.len());
    let mut vertex_uv = Vec::with_capacity(mesh.positions.len());
    for (v, p) in mesh.positions.iter().enumerate() {
        let polygon = &mesh.polygons[mesh.vertex_polygon[v] as usize];
        vertex_uv.push(vertex_uv_at(world, mesh, v));
        colour.push(world.color_at(polygon.source, *p));
    }
    let mut element_texture = Vec::with_capacity(mesh.element_count());
    let mut element_reflectance = Vec::with_capacity(mesh.element_count());
    for (e, corners) in mesh.element_corners.iter().enumerate() {
        let corners: Vec<usize> = corners
            .iter()
            .filter(|&&c| c != NO_CORNER)
            .map(|&c| c as usize)
            .collect();
        let object = mesh.patch_object(mesh.element_patch[e] as usize) as usize;
        let material = &world.source_materials[world.objects[object].material as usize];
        let c = corners.iter().map(|&v| colour[v]).sum::<Vec3>() / corners.len() as f32;
        let texture = material
            .textures
            .base_color
            .as_ref()
            .map_or(Vec3::ONE, |map| {
                let sets = [0, 1].map(|k| {
                    let uv: Vec<Vec2> = corners.iter().map(|&v| vertex_uv[v][k]).collect();
                    element_footprint(&uv)
                });
                // A texture's values lie in [0, 1]: the filter's rounding over a white region
                // (1 + 1e-7) must not make a white material's rho 1 a refused rho > 1.
                map.sample(TextureFilter::Anisotropic, &sets)
                    .truncate()
                    .clamp(Vec3::ZERO, Vec3::ONE)
            });
        let rho = material.reflectance() * c * texture;
        if !(rho.is_finite() && rho.max_element() <= 1.0 && rho.min_element() >= 0.0) {
            let name = if material.name.is_empty() {
                "(unnamed)"
            } else {
                material.name.as_str()
            };
            let texture_name = material
                .textures
                .base_color
                .as_ref()
                .map_or("(none)".to_owned(), |m| format!("{:?}", m.texture.name));
            return Err(format!(
                "material {name:?} with base colour texture {texture_name}: rho = pi k_d O_d \
                 c T = ({:.4}, {:.4}, {:.4}) on the element at ({:.3}, {:.3}, {:.3}) \
                 (texture mean there ({:.4}, {:.4}, {:.4})); radiosity needs 0 <= rho <= 1 in \
                 every channel (rho > 1 would create energy)",
                rho.x,
                rho.y,
                rho.z,
                mesh.element_centre[e].x,
                mesh.element_centre[e].y,
                mesh.element_centre[e].z,
                texture.x,
                texture.y,
                texture.z,
            ));
        }
        element_texture.push(texture);
        element_reflectance.push(rho);
    }
    Ok(ElementDetail {
        vertex_uv,
        element_texture,
        element_reflectance,
    })
}

/// uv sets 0 and 1 at display vertex `v`, from its polygon's world triangle.
#[must_use]
pub fn vertex_uv_at(world: &WorldBatch, mesh: &PatchMesh, v: usize) -> [Vec2; 2] {
    let polygon = &mesh.polygons[mesh.vertex_polygon[v] as usize];
    let t = world.triangles[polygon.source as usize];
    let l = world.barycentric(polygon.source, mesh.positions[v]);
    let at = |values: &[Vec2]| {
        l.x * values[t[0] as usize] + l.y * values[t[1] as usize] + l.z * values[t[2] as usize]
    };
    [at(&world.uvs), at(&world.uvs1)]
}

/// rho per patch: the area-weighted mean of its elements' (what the patch system solves with).
#[must_use]
pub fn patch_reflectance(mesh: &PatchMesh, element: &[Vec3]) -> Vec<Vec3> {
    let mut out = vec![Vec3::ZERO; mesh.patch_count()];
    for (e, &p) in mesh.element_patch.iter().enumerate() {
        out[p as usize] += element[e] * mesh.element_area[e];
    }
    for (p, o) in out.iter_mut().enumerate() {
        if mesh.patch_area[p] > 0.0 {
            *o /= mesh.patch_area[p];
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_quad_element_footprint_spans_its_sides() {
        let uv = [
            Vec2::ZERO,
            Vec2::new(0.5, 0.0),
            Vec2::new(0.5, 0.25),
            Vec2::new(0.0, 0.25),
        ];
        let f = element_footprint(&uv);
        assert_eq!(f.uv, Vec2::new(0.25, 0.125));
        assert_eq!(f.ddx, Vec2::new(0.5, 0.0));
        assert_eq!(f.ddy, Vec2::new(0.0, 0.25));
    }
}
