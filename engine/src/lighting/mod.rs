//! THE illumination equation, the one source of truth every pipeline calls (DESIGN 5).
//!
//! FvDFH 16.1-16.2:
//! `I = L_e + I_a k_a O_d + sum_i S_i f_att,i I_p,i [k_d O_d max(N.L_i, 0) + k_s O_s spec_i]`.
//! This module is the shading *model* (what light leaves a point); where it is evaluated
//! (flat, Gouraud, Phong) is the pipelines' business.

pub mod area_batch;
pub mod attenuation;
pub mod depth_cue;
pub mod diffuse;
pub mod equation;
pub mod lanes;
pub mod sources;
pub mod specular;
pub mod warn;

pub use depth_cue::{apply_depth_cue, depth_cue_scale};
pub use diffuse::lambert;
pub use equation::{
    LocalModel, SurfacePoint, illuminate, illuminate_scene, illuminate_unshadowed, light_terms,
    unlit_intensity,
};
pub use sources::{Incident, LightKind, LightSource, SceneLights, collect_lights};
pub use specular::{halfway_specular, phong_specular, specular_term};
pub use warn::warn_factor;
