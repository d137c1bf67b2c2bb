//! The emitting triangles as one distribution sampled by area, for next-event estimation, and
//! the density of any point on them (the multiple importance weights need both ways round).

use foley_engine::batch::WorldBatch;
use foley_engine::glam::Vec3;

use super::rng::Pcg;

/// Every triangle with `L_e > 0`, with the cumulative area to pick one by area.
#[derive(Clone, Debug, Default)]
pub struct Emitters {
    triangles: Vec<u32>,
    cumulative: Vec<f32>,
    /// Total emitting area, m^2.
    pub area: f32,
}

/// A point drawn on the emitters.
#[derive(Clone, Copy, Debug)]
pub struct EmitterSample {
    /// The triangle.
    pub triangle: u32,
    /// The point.
    pub position: Vec3,
}

impl Emitters {
    /// The emitters of `batch`.
    #[must_use]
    pub fn of(batch: &WorldBatch) -> Self {
        let mut out = Self::default();
        for t in 0..batch.triangles.len() as u32 {
            if batch.triangle_material(t).emission.max_element() > 0.0 {
                let [a, b, c] = corners(batch, t);
                out.area += 0.5 * (b - a).cross(c - a).length();
                out.triangles.push(t);
                out.cumulative.push(out.area);
            }
        }
        out
    }

    /// Whether there is nothing to sample.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.triangles.is_empty() || self.area <= 0.0
    }

    /// A point uniform over the emitting area (density `1 / area`).
    pub fn sample(&self, batch: &WorldBatch, rng: &mut Pcg) -> EmitterSample {
        let u = rng.uniform() * self.area;
        let k = self
            .cumulative
            .partition_point(|&c| c <= u)
            .min(self.triangles.len() - 1);
        let triangle = self.triangles[k];
        let [a, b, c] = corners(batch, triangle);
        let (mut s, mut t) = (rng.uniform(), rng.uniform());
        if s + t > 1.0 {
            (s, t) = (1.0 - s, 1.0 - t);
        }
        EmitterSample {
            triangle,
            position: a + (b - a) * s + (c - a) * t,
        }
    }

    /// The solid-angle density of sampling direction `to_light` (unit) from a point, the light
    /// `distance` away and seen at `cos_light` on the emitter: `d^2 / (cos A)`.
    #[must_use]
    pub fn solid_angle_pdf(&self, distance: f32, cos_light: f32) -> f32 {
        if cos_light <= 0.0 {
            return 0.0;
        }
        distance * distance / (cos_light * self.area)
    }
}

/// The three corners of triangle `t`.
#[must_use]
pub fn corners(batch: &WorldBatch, t: u32) -> [Vec3; 3] {
    batch.triangles[t as usize].map(|v| batch.positions[v as usize])
}

/// Unit geometric normal of triangle `t` (front: counter-clockwise).
#[must_use]
pub fn geometric_normal(batch: &WorldBatch, t: u32) -> Vec3 {
    let [a, b, c] = corners(batch, t);
    (b - a).cross(c - a).normalize_or_zero()
}
