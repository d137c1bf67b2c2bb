//! Surface detail (FvDFH 16.3): texture maps with footprint filtering and solid textures.
//!
//! Textures are world data: decoded once at load ([`image::Texture`], 8-bit texels and a mip
//! chain), shared between materials through `Arc` ([`TextureMap`]), sampled over the pixel's
//! footprint ([`footprint`]). A material's maps live in [`SurfaceTextures`]; at a shaded point
//! [`detail::textured_model`] folds them into the illumination equation's coefficients, and
//! [`bump::perturbed_normal`] tilts the shading normal (Blinn's bumps, glTF's normal maps).

pub mod bump;
pub mod detail;
pub mod encoding;
pub mod footprint;
pub mod image;
pub mod lanes;
#[cfg(target_arch = "x86_64")]
mod lanes_avx2;
pub mod sampler;
pub mod solid;
pub mod transform;

use std::sync::Arc;

use glam::Vec4;

pub use bump::{BumpMap, NormalMap, TangentFrame, perturbed_normal};
pub(crate) use detail::modulation_lanes;
pub use detail::{
    Modulation, ModulationLanes, SurfaceSample, modulated_model, modulation, textured_model,
};
pub use encoding::TexelEncoding;
pub use footprint::{Footprint, TextureFilter, sample_footprint};
pub use image::{MipLevel, Texture};
pub use lanes::FootprintLanes;
pub use sampler::{Sampler, Wrap};
pub use solid::{SolidKind, SolidTexture};
pub use transform::UvTransform;

/// A texture as a material uses it: the shared image, the sampler, which texture coordinate
/// set (glTF `texCoord`, 0 or 1) and `KHR_texture_transform`.
#[derive(Clone, Debug)]
pub struct TextureMap {
    /// The shared, decoded texture.
    pub texture: Arc<Texture>,
    /// Wrap and magnification.
    pub sampler: Sampler,
    /// Texture coordinate set, 0 or 1.
    pub tex_coord: u8,
    /// Applied to the coordinates before lookup.
    pub transform: UvTransform,
}

impl PartialEq for TextureMap {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.texture, &other.texture)
            && self.sampler == other.sampler
            && self.tex_coord == other.tex_coord
            && self.transform == other.transform
    }
}

impl TextureMap {
    /// A map of `texture` with the default sampler, set 0, no transform.
    #[must_use]
    pub fn new(texture: Arc<Texture>) -> Self {
        Self {
            texture,
            sampler: Sampler::default(),
            tex_coord: 0,
            transform: UvTransform::default(),
        }
    }

    /// The filtered value over the footprint given per coordinate set, linear RGBA.
    #[must_use]
    #[inline(always)]
    pub fn sample(&self, filter: TextureFilter, sets: &[Footprint; 2]) -> Vec4 {
        let f = &sets[usize::from(self.tex_coord.min(1))];
        let f = if self.transform.is_identity() {
            *f
        } else {
            Footprint {
                uv: self.transform.point(f.uv),
                ddx: self.transform.vector(f.ddx),
                ddy: self.transform.vector(f.ddy),
            }
        };
        sample_footprint(&self.texture, &self.sampler, filter, &f)
    }
}

/// Every texture of a material (glTF's maps and `extras.foley.solid`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SurfaceTextures {
    /// Multiplies O_d (glTF `baseColorTexture`, sRGB).
    pub base_color: Option<TextureMap>,
    /// Multiplies L_e (glTF `emissiveTexture`, sRGB).
    pub emissive: Option<TextureMap>,
    /// Scales the ambient term: `1 + strength (r - 1)` (glTF `occlusionTexture`, linear).
    pub occlusion: Option<TextureMap>,
    /// glTF `occlusionTexture.strength`, in [0, 1].
    pub occlusion_strength: f32,
    /// A 3-D texture of the object-space point replacing O_d (Peachey 1985, Perlin 1985).
    pub solid: Option<SolidTexture>,
    /// Blinn's height map (`extras.foley.bump`).
    pub bump: Option<BumpMap>,
    /// glTF's tangent-space normal map (`normalTexture`).
    pub normal: Option<NormalMap>,
}

impl SurfaceTextures {
    /// Whether any map is present.
    #[must_use]
    pub fn any(&self) -> bool {
        self.base_color.is_some()
            || self.emissive.is_some()
            || self.occlusion.is_some()
            || self.solid.is_some()
            || self.bump_mapped()
    }

    /// Whether a bump or normal map perturbs the shading normal.
    #[must_use]
    pub fn bump_mapped(&self) -> bool {
        self.bump.is_some() || self.normal.is_some()
    }

    /// Every map that samples a texture image.
    pub fn maps(&self) -> impl Iterator<Item = &TextureMap> {
        [&self.base_color, &self.emissive, &self.occlusion]
            .into_iter()
            .flatten()
            .chain(self.bump.as_ref().map(|b| &b.map))
            .chain(self.normal.as_ref().map(|n| &n.map))
    }

    /// The textures of [`Self::maps`] (one per map: a texture two maps share comes twice).
    pub fn textures(&self) -> impl Iterator<Item = &Arc<Texture>> {
        self.maps().map(|m| &m.texture)
    }
}
