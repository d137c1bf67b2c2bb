//! The render target of a camera: linear radiance per pixel, and what display made of it.

use bevy_ecs::prelude::*;
use glam::Vec3;

/// Linear RGB radiance per pixel, rows from the top; written by rasterize, read by display.
#[derive(Component, Clone, Debug, Default, PartialEq)]
pub struct Framebuffer {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Linear radiance, `width * height`, row-major from the top.
    pub color: Vec<Vec3>,
    /// Displayable values in [0, 1] after overflow control (linear, not yet sRGB-encoded).
    pub display: Vec<Vec3>,
}

impl Framebuffer {
    /// A black framebuffer.
    #[must_use]
    pub fn new(width: u32, height: u32) -> Self {
        let n = width as usize * height as usize;
        Self {
            width,
            height,
            color: vec![Vec3::ZERO; n],
            display: Vec::new(),
        }
    }

    /// Radiance at pixel (x, y).
    #[must_use]
    pub fn pixel(&self, x: u32, y: u32) -> Vec3 {
        self.color[(y * self.width + x) as usize]
    }
}
