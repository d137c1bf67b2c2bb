//! Shading *frequency* (FvDFH 16.2): where the illumination equation is evaluated. Flat: once
//! per polygon; Gouraud: at vertices, colours interpolated; Phong: normals interpolated, the
//! equation per pixel. The model itself is [`crate::lighting`].

pub mod bumped;
pub mod flat;
pub mod gouraud;
pub mod phong;
pub mod polygons;
pub mod rasterize;
pub mod textured;

pub use rasterize::{raster_params, rasterize_colors};
