//! Texture mapping into the illumination equation (FvDFH 16.3.2): at a shaded point the
//! material's maps modulate its coefficients, after which the one equation of
//! [`crate::lighting`] runs unchanged.
//!
//! - O_d (in both `k_a O_d` and `k_d O_d`) times the base colour texture, the vertex colour
//!   (glTF `COLOR_0`) and the solid texture;
//! - `k_a O_d` times `1 + strength (occlusion - 1)` (glTF's ambient occlusion);
//! - L_e times the emissive texture.

use glam::Vec3;

use super::{Footprint, SurfaceTextures, TextureFilter};
use crate::lighting::LocalModel;

/// What a pipeline knows at a shaded point for its surface detail.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfaceSample {
    /// The footprint in each texture coordinate set (0 and 1).
    pub uv: [Footprint; 2],
    /// Interpolated vertex colour (white without `COLOR_0`).
    pub color: Vec3,
    /// The point in the object's own frame (solid textures).
    pub object_point: Vec3,
}

/// `model` with its coefficients modulated by `textures` at `sample`.
#[must_use]
#[inline]
pub fn textured_model(
    model: &LocalModel,
    textures: &SurfaceTextures,
    filter: TextureFilter,
    sample: &SurfaceSample,
) -> LocalModel {
    let mut m = *model;
    let mut od = sample.color;
    if let Some(map) = &textures.base_color {
        od *= map.sample(filter, &sample.uv).truncate();
    }
    if let Some(solid) = &textures.solid {
        od *= solid.color(sample.object_point);
    }
    m.kd_od *= od;
    m.ka_od *= od;
    if let Some(map) = &textures.occlusion {
        let occlusion = map.sample(filter, &sample.uv).x;
        m.ka_od *= 1.0 + textures.occlusion_strength * (occlusion - 1.0);
    }
    if let Some(map) = &textures.emissive {
        m.emission *= map.sample(filter, &sample.uv).truncate();
    }
    m
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use glam::Vec2;

    use super::*;
    use crate::scene::Material;
    use crate::texture::{TexelEncoding, Texture, TextureMap};

    #[test]
    fn base_colour_and_vertex_colour_multiply_od() {
        let texture = Texture::from_rgba8("red", 1, 1, vec![[255, 0, 0, 255]], TexelEncoding::Srgb);
        let textures = SurfaceTextures {
            base_color: Some(TextureMap::new(Arc::new(texture))),
            ..SurfaceTextures::default()
        };
        let model = LocalModel::from_material(&Material::lambertian(Vec3::splat(0.5)));
        let f = Footprint {
            uv: Vec2::splat(0.5),
            ..Footprint::default()
        };
        let sample = SurfaceSample {
            uv: [f; 2],
            color: Vec3::new(1.0, 1.0, 0.5),
            object_point: Vec3::ZERO,
        };
        let m = textured_model(&model, &textures, TextureFilter::default(), &sample);
        assert!((m.kd_od - model.kd_od * Vec3::new(1.0, 0.0, 0.0)).length() < 1e-7);
        assert_eq!(m.ka_od, Vec3::new(0.5, 0.0, 0.0));
    }
}
