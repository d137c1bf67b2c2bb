//! The world's vocabulary: components and resources users touch (DESIGN 3).
//!
//! Components stay the source of truth; pipelines extract flat batches from them.

pub mod camera;
pub mod default_lights;
pub mod detail;
pub mod framebuffer;
pub mod light;
pub mod material;
pub mod mesh;
pub mod patch;
pub mod precision;
pub mod radiometry;
pub mod settings;
pub mod transform;
pub mod view;

pub use camera::{Camera, Projection};
pub use detail::{DetailOf, DetailRank};
pub use framebuffer::Framebuffer;
pub use light::{AreaLight, Attenuation, DirectionalLight, Flaps, PointLight, WarnLight};
pub use material::{Material, SpecularModel, TransparencyMode};
pub use mesh::{Mesh, MeshData};
pub use patch::Patch;
pub use settings::{Ambient, DepthCue, Overflow, OverflowMode, RenderSettings};
pub use transform::{GlobalTransform, Transform, propagate_transforms};
pub use view::{ActiveCamera, View, select_view};
