//! Light sources of the chapter: point, directional and Warn lights, and emissive area lights.
//!
//! A light's position and orientation come from its entity's `GlobalTransform`.

use bevy_ecs::prelude::*;
use glam::Vec3;

/// Light-source attenuation f_att.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Attenuation {
    /// The chapter's `min(1 / (c1 + c2 d + c3 d^2), 1)`.
    Chapter {
        /// Constant term.
        c1: f32,
        /// Linear term, per metre.
        c2: f32,
        /// Quadratic term, per square metre.
        c3: f32,
    },
    /// Physical `1/d^2`, with d bounded below by [`Attenuation::MIN_DISTANCE`].
    InverseSquare,
}

impl Attenuation {
    /// Smallest distance used by [`Attenuation::InverseSquare`], metres. Fixed (not scene
    /// relative) so an image does not change with the scene's extent.
    pub const MIN_DISTANCE: f32 = 1e-6;
}

/// An isotropic point source of intensity I_p (W/sr).
#[derive(Component, Clone, Copy, Debug, PartialEq)]
#[require(crate::scene::Transform)]
pub struct PointLight {
    /// I_p per channel, W/sr.
    pub intensity: Vec3,
    /// f_att.
    pub attenuation: Attenuation,
    /// Whether the light casts shadows (S_i computed).
    pub shadows: bool,
}

/// A light at infinity shining along its entity's local -Z, irradiance I_p (W/m^2).
#[derive(Component, Clone, Copy, Debug, PartialEq)]
#[require(crate::scene::Transform)]
pub struct DirectionalLight {
    /// I_p per channel, W/m^2 on a surface facing the light.
    pub irradiance: Vec3,
    /// Whether the light casts shadows.
    pub shadows: bool,
}

/// Slabs `[min, max]` in the light's own frame bounding where a Warn light shines ("flaps").
/// Frame: +z along the beam, x and y the light node's x and y.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Flaps {
    /// Slab along the light's x axis.
    pub x: Option<[f32; 2]>,
    /// Slab along the light's y axis.
    pub y: Option<[f32; 2]>,
    /// Slab along the beam.
    pub z: Option<[f32; 2]>,
}

/// Warn's spotlight: `I_p cos^p(gamma)` about the beam axis, limited by a cone of half-angle
/// delta and by flaps. The beam points along the entity's local -Z (glTF spot convention); the
/// Warn frame's +z is that beam direction.
#[derive(Component, Clone, Copy, Debug, PartialEq)]
#[require(crate::scene::Transform)]
pub struct WarnLight {
    /// I_p on the axis, W/sr.
    pub intensity: Vec3,
    /// Concentration exponent p (>= 0).
    pub p: f32,
    /// Cone half-angle delta, radians; `None` is no cone.
    pub cone: Option<f32>,
    /// glTF spot falloff `(inner, outer)` half-angles, radians, smooth between; `None` if unused.
    pub smooth_cone: Option<(f32, f32)>,
    /// Flaps in the light's frame.
    pub flaps: Flaps,
    /// f_att.
    pub attenuation: Attenuation,
    /// Whether the light casts shadows.
    pub shadows: bool,
    /// One-sided (area-light samples): no light behind the plane z = 0 of its frame.
    pub one_sided: bool,
}

/// Marks an emissive mesh entity as an area light for the local pipelines: it is sampled as
/// `samples` Warn lights with p = 1 and `I_p = L_e A_k`.
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub struct AreaLight {
    /// Number of Warn samples over the emitter's area.
    pub samples: u32,
    /// Whether the samples cast shadows.
    pub shadows: bool,
}
