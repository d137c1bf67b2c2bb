//! Radiosity patches (FvDFH 16.13.1; Cohen and Greenberg 1985): the pieces of surface the
//! radiosity equation is written over, `B_i = E_i + rho_i sum_j F_ij B_j`.

use bevy_ecs::prelude::*;
use glam::Vec3;

/// One patch of a surface, as the radiosity pipeline's first pass leaves it: geometry, the
/// diffuse reflectance and emission of its material, and the solved radiosity. Spawned (and
/// replaced) by the pipeline each time the first pass runs; the solver itself works on flat
/// arrays, these are the interface users read.
#[derive(Component, Clone, Debug, PartialEq)]
pub struct Patch {
    /// The mesh entity the patch was cut from.
    pub source: Entity,
    /// Area A_i, m^2.
    pub area: f32,
    /// Centroid, world space (absolute), metres.
    pub centre: Vec3,
    /// Unit normal of the emitting and receiving side.
    pub normal: Vec3,
    /// Diffuse reflectance rho = pi k_d O_d, each channel in [0, 1).
    pub reflectance: Vec3,
    /// Emitted radiosity E = pi L_e plus the punctual lights' reflected share, W/m^2.
    pub emission: Vec3,
    /// Radiosity B, W/m^2 (radiance leaving it is B / pi).
    pub radiosity: Vec3,
    /// Unshot radiosity dB (progressive refinement; 0 after a gathering solve), W/m^2.
    pub unshot: Vec3,
}
