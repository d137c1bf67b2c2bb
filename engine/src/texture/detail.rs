//! Texture mapping into the illumination equation (FvDFH 16.3.2): at a shaded point the
//! material's maps modulate its coefficients, after which the one equation of
//! [`crate::lighting`] runs unchanged.
//!
//! - O_d (in both `k_a O_d` and `k_d O_d`) times the base colour texture, the vertex colour
//!   (glTF `COLOR_0`) and the solid texture;
//! - `k_a O_d` times `1 + strength (occlusion - 1)` (glTF's ambient occlusion);
//! - L_e times the emissive texture.

use glam::Vec3;

use super::lanes::Lanes;
use super::{Footprint, FootprintLanes, SurfaceTextures, TextureFilter};
use crate::lighting::LocalModel;
use crate::raster::LANES;
use crate::simd::{Avx2, mul8};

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

/// What the maps multiply at a shaded point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Modulation {
    /// O_d's factor: base colour texture x vertex colour x solid texture.
    pub od: Vec3,
    /// The ambient term's: `1 + strength (occlusion - 1)` (1 without an occlusion map).
    pub ambient: f32,
    /// L_e's: the emissive texture (1 without one).
    pub emission: Vec3,
}

/// The factors `textures` give at `sample` (only the maps present are filtered).
#[must_use]
#[inline(always)] // into the rasterizer's AVX2 build of the tile pass
pub fn modulation(
    textures: &SurfaceTextures,
    filter: TextureFilter,
    sample: &SurfaceSample,
) -> Modulation {
    let mut od = sample.color;
    if let Some(map) = &textures.base_color {
        od *= map.sample(filter, &sample.uv).truncate();
    }
    if let Some(solid) = &textures.solid {
        od *= solid.color(sample.object_point);
    }
    let ambient = match &textures.occlusion {
        Some(map) => 1.0 + textures.occlusion_strength * (map.sample(filter, &sample.uv).x - 1.0),
        None => 1.0,
    };
    let emission = match &textures.emissive {
        Some(map) => map.sample(filter, &sample.uv).truncate(),
        None => Vec3::ONE,
    };
    Modulation {
        od,
        ambient,
        emission,
    }
}

/// [`Modulation`] for a rasterizer span's lanes, one array per quantity (so the products run
/// across the lanes and a span shader reads them without a transpose).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModulationLanes {
    /// O_d's factor per channel and lane.
    pub od: [Lanes; 3],
    /// The ambient term's factor per lane.
    pub ambient: Lanes,
    /// L_e's factor per channel and lane.
    pub emission: [Lanes; 3],
}

impl ModulationLanes {
    /// Lane `l` as one [`Modulation`].
    #[must_use]
    #[inline(always)]
    pub fn lane(&self, l: usize) -> Modulation {
        Modulation {
            od: Vec3::new(self.od[0][l], self.od[1][l], self.od[2][l]),
            ambient: self.ambient[l],
            emission: Vec3::new(
                self.emission[0][l],
                self.emission[1][l],
                self.emission[2][l],
            ),
        }
    }
}

/// [`modulation`] at the first `len` lanes of a rasterizer span: the maps filtered for all
/// lanes at once ([`super::lanes`]), `color` (white when `None`) and `object_point` giving the
/// vertex colour and object-space point per channel and lane, `simd` the tile pass's build
/// ([`crate::raster::Span`]'s token). The same values as [`modulation`] lane by lane (lanes
/// past `len` are unspecified).
#[must_use]
#[inline(always)] // into the rasterizer's AVX2 build of the tile pass
#[allow(clippy::needless_range_loop)] // lanes index several arrays alike
pub(crate) fn modulation_lanes(
    simd: Option<Avx2>,
    textures: &SurfaceTextures,
    filter: TextureFilter,
    sets: &[FootprintLanes; 2],
    (color, object_point): (Option<&[Lanes; 3]>, &[Lanes; 3]),
    len: usize,
) -> ModulationLanes {
    let mut out = ModulationLanes {
        od: color.copied().unwrap_or([[1.0; LANES]; 3]),
        ambient: [1.0; LANES],
        emission: [[1.0; LANES]; 3],
    };
    if let Some(map) = &textures.base_color {
        let c = map.sample_lanes(simd, filter, sets, len);
        for k in 0..3 {
            out.od[k] = mul8(simd, &out.od[k], &c[k]);
        }
    }
    if let Some(solid) = &textures.solid {
        for l in 0..len {
            let p = Vec3::new(object_point[0][l], object_point[1][l], object_point[2][l]);
            let c = solid.color(p);
            (out.od[0][l], out.od[1][l], out.od[2][l]) =
                (out.od[0][l] * c.x, out.od[1][l] * c.y, out.od[2][l] * c.z);
        }
    }
    if let Some(map) = &textures.occlusion {
        let c = map.sample_lanes(simd, filter, sets, len);
        for l in 0..LANES {
            out.ambient[l] = 1.0 + textures.occlusion_strength * (c[0][l] - 1.0);
        }
    }
    if let Some(map) = &textures.emissive {
        out.emission = map.sample_lanes(simd, filter, sets, len);
    }
    out
}

/// `model` with its coefficients modulated by `textures` at `sample`.
#[must_use]
#[inline(always)] // into the rasterizer's AVX2 build of the tile pass
pub fn textured_model(
    model: &LocalModel,
    textures: &SurfaceTextures,
    filter: TextureFilter,
    sample: &SurfaceSample,
) -> LocalModel {
    modulated_model(model, &modulation(textures, filter, sample))
}

/// `model` with its coefficients times the factors `f`.
#[must_use]
#[inline(always)]
pub fn modulated_model(model: &LocalModel, f: &Modulation) -> LocalModel {
    let mut m = *model;
    // Factors of 1 (maps absent) leave a coefficient as it was, bit for bit.
    m.kd_od *= f.od;
    m.ka_od *= f.od;
    m.ka_od *= f.ambient;
    m.emission *= f.emission;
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
