//! Materials with every coefficient of the chapter's illumination equation (DESIGN 5 and 6).

use bevy_ecs::prelude::*;
use glam::Vec3;

use crate::texture::SurfaceTextures;

/// Which specular term the material uses.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum SpecularModel {
    /// Phong's `max(R.V, 0)^n`, `R = 2N(N.L) - L`.
    #[default]
    Phong,
    /// Blinn's halfway vector, `max(N.H, 0)^n`, `H = (L + V)/|L + V|`.
    Halfway,
}

/// How a transparent surface composites what lies behind it (FvDFH 16.5).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum TransparencyMode {
    /// `(1 - k_t1) I_1 + k_t1 I_2`.
    Interpolated,
    /// A mask draws only some pixels of the transparent surface.
    ScreenDoor,
    /// `I_1 + k_t1 O_t I_2`.
    #[default]
    Filtered,
    /// Snell's law with total internal reflection (ray tracer).
    Refractive,
}

/// The surface's response to light. Colours are linear RGB.
#[derive(Component, Clone, Debug, PartialEq)]
pub struct Material {
    /// Diagnostic name (glTF material name).
    pub name: String,
    /// Diffuse colour O_d.
    pub od: Vec3,
    /// Diffuse coefficient k_d (default 1/pi: Lambertian `baseColor / pi`).
    pub kd: f32,
    /// Ambient coefficient k_a.
    pub ka: f32,
    /// Specular coefficient k_s.
    pub ks: f32,
    /// Specular exponent n (>= 0).
    pub n: f32,
    /// Specular colour O_s.
    pub os: Vec3,
    /// Phong or halfway specular.
    pub specular: SpecularModel,
    /// Weight of the mirror ray k_r (ray tracer).
    pub kr: f32,
    /// Transmission coefficient k_t.
    pub kt: f32,
    /// Transmission colour O_t.
    pub ot: Vec3,
    /// Index of refraction eta.
    pub eta: f32,
    /// How transparency composites.
    pub transparency: TransparencyMode,
    /// Emitted radiance L_e, W/(sr m^2).
    pub emission: Vec3,
    /// glTF `doubleSided`: false means black and non-emitting seen from the back.
    pub double_sided: bool,
    /// Texture maps and solid textures modulating the coefficients (FvDFH 16.3).
    pub textures: SurfaceTextures,
}

impl Default for Material {
    fn default() -> Self {
        Self {
            name: String::new(),
            od: Vec3::ONE,
            kd: std::f32::consts::FRAC_1_PI,
            ka: 1.0,
            ks: 0.0,
            n: 1.0,
            os: Vec3::ONE,
            specular: SpecularModel::Phong,
            kr: 0.0,
            kt: 0.0,
            ot: Vec3::ONE,
            eta: 1.5,
            transparency: TransparencyMode::Filtered,
            emission: Vec3::ZERO,
            double_sided: false,
            textures: SurfaceTextures::default(),
        }
    }
}

impl Material {
    /// A Lambertian material of albedo `rho` (k_d = 1/pi, O_d = rho).
    #[must_use]
    pub fn lambertian(rho: Vec3) -> Self {
        Self {
            od: rho,
            ..Self::default()
        }
    }

    /// Whether the surface emits.
    #[must_use]
    pub fn is_emissive(&self) -> bool {
        self.emission.max_element() > 0.0
    }

    /// Diffuse reflectance as radiosity sees it: rho = pi k_d O_d.
    #[must_use]
    pub fn reflectance(&self) -> Vec3 {
        std::f32::consts::PI * self.kd * self.od
    }
}
