//! Ray acceleration (DESIGN 2): rays checked before they reach obvhs, a CWBVH over the world's
//! triangles rebuilt only when the geometry changed, a watertight ray-triangle test (Woop,
//! Benthin and Wald 2013) and ray origins offset by a bound on their own rounding error (Pharr,
//! Jakob and Humphreys, PBRT 3.9), so secondary rays neither re-hit their surface nor leak, at
//! any scale.
//!
//! Single rays walk decoded nodes ([`wide`]) nearest child first ([`single`]), testing a leaf's
//! triangles at once in lanes ([`leaf`]); packets walk the same nodes ([`packet`]).
//!
//! The radiosity pipeline's ray-cast form factors use [`SceneBvh::occluded`] for visibility.

pub mod bvh;
pub mod collapse;
pub mod detail;
pub mod leaf;
pub mod node;
pub mod offset;
pub mod packet;
pub mod phases;
pub mod ray;
pub mod single;
pub mod watertight;
pub mod wide;

pub use bvh::{Hit, SceneBvh, TraversalCounts, build_scene_bvh};
pub use offset::{offset_ray_origin, point_error};
pub use packet::PACKET;
pub use phases::BuildPhases;
pub use ray::{Ray, RayError};
pub use watertight::{RayPrecomputed, intersect_triangle};
