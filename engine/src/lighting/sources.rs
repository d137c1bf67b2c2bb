//! Light sources flattened for the hot loops: every light kind, and area lights as sets of
//! one-sided Warn samples (DESIGN 5), in world space.

use bevy_ecs::prelude::*;
use glam::{Mat3, Vec3};

use super::warn::warn_factor;
use crate::batch::{WorldOrigin, unit_normal};
use crate::scene::{
    AreaLight, Attenuation, DirectionalLight, Flaps, GlobalTransform, Material, Mesh, PointLight,
    WarnLight,
};

/// Which equation a [`LightSource`] follows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LightKind {
    /// Isotropic point light.
    Point,
    /// Light at infinity.
    Directional,
    /// Warn light (also every area-light sample).
    Warn,
}

/// A light in world space, ready to evaluate at any point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightSource {
    /// Kind.
    pub kind: LightKind,
    /// Position, world space (unused for directional).
    pub position: Vec3,
    /// Light frame: columns x, y and z = beam (Warn) or direction of travel (directional).
    pub frame: Mat3,
    /// I_p: W/sr (point, Warn) or W/m^2 (directional).
    pub intensity: Vec3,
    /// f_att (point, Warn).
    pub attenuation: Attenuation,
    /// Warn exponent p.
    pub p: f32,
    /// cos(delta) of the Warn cone.
    pub cos_cone: Option<f32>,
    /// glTF spot falloff (cos inner, cos outer).
    pub smooth: Option<(f32, f32)>,
    /// Warn flaps (light frame).
    pub flaps: Flaps,
    /// No light behind the frame's z = 0 plane.
    pub one_sided: bool,
    /// Whether shadows are computed for this light.
    pub shadows: bool,
    /// The emitter entity, for area-light samples (so its own surface is not an occluder).
    pub emitter: Option<Entity>,
}

/// What a light delivers at a point: direction, distance and `f_att I_p` times Warn's factor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Incident {
    /// Unit vector from the point towards the light, L.
    pub to_light: Vec3,
    /// Distance to the light (infinite for directional), metres.
    pub distance: f32,
    /// What the equation multiplies the reflection terms by: `f_att I_p warn(gamma)` per
    /// channel (irradiance on a surface facing the light: W/m^2).
    pub attenuated_intensity: Vec3,
}

impl LightSource {
    /// What this light delivers at `point`, or `None` if nothing (outside cone or flaps, behind a
    /// one-sided emitter, or at the light's own position).
    #[must_use]
    #[inline]
    pub fn incident(&self, point: Vec3) -> Option<Incident> {
        match self.kind {
            LightKind::Directional => Some(Incident {
                to_light: -self.frame.z_axis,
                distance: f32::INFINITY,
                attenuated_intensity: self.intensity,
            }),
            LightKind::Point => {
                let (to_light, distance) = direction_and_distance(self.position - point)?;
                Some(Incident {
                    to_light,
                    distance,
                    attenuated_intensity: self.intensity * self.attenuation.factor(distance),
                })
            }
            LightKind::Warn => {
                let offset = self.position - point;
                let (to_light, distance) = direction_and_distance(offset)?;
                let plain = self.cos_cone.is_none()
                    && self.smooth.is_none()
                    && self.flaps == Flaps::default();
                let w = if plain {
                    // Only cos^p(gamma) (every area-light sample): no frame change needed.
                    let cos_gamma = -to_light.dot(self.frame.z_axis);
                    if self.p == 0.0 {
                        if self.one_sided && cos_gamma <= 0.0 {
                            0.0
                        } else {
                            1.0
                        }
                    } else if cos_gamma <= 0.0 {
                        0.0
                    } else if self.p == 1.0 {
                        cos_gamma.min(1.0)
                    } else {
                        cos_gamma.min(1.0).powf(self.p)
                    }
                } else {
                    // The point in the light's frame: +z along the beam.
                    let p_light = self.frame.transpose() * (-offset);
                    warn_factor(
                        p_light,
                        self.p,
                        self.cos_cone,
                        self.smooth,
                        &self.flaps,
                        self.one_sided,
                    )
                };
                (w > 0.0).then(|| Incident {
                    to_light,
                    distance,
                    attenuated_intensity: self.intensity * (w * self.attenuation.factor(distance)),
                })
            }
        }
    }
}

/// The unit vector along `offset` and its length (one square root), `None` at zero length.
#[inline]
fn direction_and_distance(offset: Vec3) -> Option<(Vec3, f32)> {
    let distance = offset.length();
    (distance > 0.0 && distance.is_finite()).then(|| (offset * (1.0 / distance), distance))
}

/// Every light of the scene in world space (relative to [`WorldOrigin`]), rebuilt each frame
/// (lights are few).
#[derive(Resource, Clone, Debug, Default)]
pub struct SceneLights {
    /// Point, directional and Warn lights.
    pub punctual: Vec<LightSource>,
    /// Area-light samples.
    pub area: Vec<LightSource>,
    /// The same samples in structure-of-arrays form, when they all have the plain form.
    pub area_batch: Option<super::area_batch::AreaBatch>,
    /// The emitters the samples came from, for pipelines that draw their own samples per
    /// shading point (the ray tracer: a fixed set of samples would leave stepped penumbrae
    /// that no number of rays per pixel smooths).
    pub emitters: Vec<AreaEmitter>,
}

/// An emissive surface in world space, to be sampled as Warn (p = 1) lights. What does not
/// change from sample to sample (areas, each triangle's light frame) is computed once, so
/// drawing a new set per shading point costs only the positions.
#[derive(Clone, Debug, Default)]
pub struct AreaEmitter {
    /// Its triangles, world space (relative to the world origin).
    triangles: Vec<[Vec3; 3]>,
    /// Area of each triangle.
    areas: Vec<f32>,
    /// Sum of `areas`.
    total_area: f32,
    /// Per triangle, the sample light of each emitting side (position to be set).
    templates: Vec<LightSource>,
    /// Sides that emit (1 or 2).
    sides: usize,
    /// Number of samples.
    samples: u32,
}

impl AreaEmitter {
    /// An emitter of radiance `emission` over `triangles`, sampled `samples` times; `mirrored`
    /// when a mirroring transform turned the winding (and the face normals) around.
    #[must_use]
    pub fn new(
        triangles: Vec<[Vec3; 3]>,
        emission: Vec3,
        (double_sided, mirrored): (bool, bool),
        shadows: bool,
        samples: u32,
        entity: Option<Entity>,
    ) -> Self {
        let areas: Vec<f32> = triangles.iter().map(triangle_area).collect();
        let total_area: f32 = areas.iter().sum();
        let share = if samples > 0 {
            total_area / samples as f32
        } else {
            0.0
        };
        let sides: &[f32] = if double_sided { &[1.0, -1.0] } else { &[1.0] };
        let templates = triangles
            .iter()
            .flat_map(|t| {
                let n = unit_normal((t[1] - t[0]).cross(t[2] - t[0]));
                let n = if mirrored { -n } else { n };
                sides.iter().map(move |side| {
                    area_sample_light(t[0], n * *side, emission * share, shadows, entity)
                })
            })
            .collect();
        Self {
            triangles,
            areas,
            total_area,
            templates,
            sides: sides.len(),
            samples,
        }
    }

    /// Appends its `samples` Warn lights to `out`, the stratified pattern of [`area_samples`]
    /// shifted by `rotation` in [0, 1)^2 (Cranley-Patterson rotation: still one sample per
    /// equal-area slot, but at a different place for every shading point).
    pub fn samples_into(&self, rotation: (f32, f32), out: &mut Vec<LightSource>) {
        self.sample_subset_into(rotation, (0, 1), out);
    }

    /// The samples `first, first + stride, ...` of [`Self::samples_into`]'s pattern, each
    /// carrying `stride` times its light: `stride` image samples of one pixel, each taking its
    /// own subset, together light it with the whole stratified pattern for the rays of one.
    pub fn sample_subset_into(
        &self,
        rotation: (f32, f32),
        (first, stride): (u32, u32),
        out: &mut Vec<LightSource>,
    ) {
        let total = self.total_area;
        if total <= 0.0 || !total.is_finite() || self.samples == 0 || self.triangles.is_empty() {
            return;
        }
        let count = self.samples;
        let stride = stride.max(1);
        let scale = stride as f32;
        let mut tri = 0usize;
        let mut below = 0.0f32;
        for k in (first..count).step_by(stride as usize) {
            let target = ((k as f32 + rotation.0) / count as f32).min(1.0) * total;
            while tri + 1 < self.triangles.len() && below + self.areas[tri] < target {
                below += self.areas[tri];
                tri += 1;
            }
            let position = slot_point(
                &self.triangles[tri],
                (target - below) / self.areas[tri].max(f32::MIN_POSITIVE),
                (0.5 + rotation.1 + k as f32 * 0.618_034).fract(),
            );
            for side in 0..self.sides {
                let mut light = self.templates[tri * self.sides + side];
                light.position = position;
                light.intensity *= scale;
                out.push(light);
            }
        }
    }
}

/// The point of triangle `t` at fraction `s` of its area along the slot and `u` across it
/// (a uniform map of the unit square onto the triangle).
#[inline]
fn slot_point(t: &[Vec3; 3], s: f32, u: f32) -> Vec3 {
    let r = s.clamp(0.0, 1.0).sqrt();
    t[0] * (1.0 - r) + t[1] * (r * (1.0 - u)) + t[2] * (r * u)
}

/// One area-light sample: a one-sided Warn light with p = 1 along `beam`, `I_p = L_e A_k`,
/// `f_att = 1/d^2`.
pub(crate) fn area_sample_light(
    position: Vec3,
    beam: Vec3,
    intensity: Vec3,
    shadows: bool,
    emitter: Option<Entity>,
) -> LightSource {
    let x = beam.any_orthonormal_vector();
    LightSource {
        kind: LightKind::Warn,
        position,
        frame: Mat3::from_cols(x, beam.cross(x), beam),
        intensity,
        attenuation: Attenuation::InverseSquare,
        p: 1.0,
        cos_cone: None,
        smooth: None,
        flaps: Flaps::default(),
        one_sided: true,
        shadows,
        emitter,
    }
}

impl SceneLights {
    /// All light sources.
    pub fn iter(&self) -> impl Iterator<Item = &LightSource> + Clone {
        self.punctual.iter().chain(self.area.iter())
    }

    /// Number of light sources.
    #[must_use]
    pub fn len(&self) -> usize {
        self.punctual.len() + self.area.len()
    }

    /// Whether there is no light at all.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// A rotation-only frame from a transform: columns x, y and the local -Z (beam).
fn beam_frame(global: &GlobalTransform) -> Mat3 {
    let m = Mat3::from(global.0.matrix3);
    let x = m.x_axis.normalize_or_zero();
    let y = m.y_axis.normalize_or_zero();
    let z = (-m.z_axis).normalize_or_zero();
    Mat3::from_cols(x, y, z)
}

/// Traverse database (lights): the point, directional and Warn lights in world space.
pub fn collect_lights(
    origin: Res<WorldOrigin>,
    mut lights: ResMut<SceneLights>,
    points: Query<(&PointLight, &GlobalTransform)>,
    directionals: Query<(&DirectionalLight, &GlobalTransform)>,
    warns: Query<(&WarnLight, &GlobalTransform)>,
) {
    let out = &mut lights.punctual;
    out.clear();
    let base = LightSource {
        kind: LightKind::Point,
        position: Vec3::ZERO,
        frame: Mat3::IDENTITY,
        intensity: Vec3::ZERO,
        attenuation: Attenuation::InverseSquare,
        p: 0.0,
        cos_cone: None,
        smooth: None,
        flaps: Flaps::default(),
        one_sided: false,
        shadows: false,
        emitter: None,
    };
    for (light, global) in &points {
        out.push(LightSource {
            position: origin.relative(global.translation()),
            intensity: light.intensity,
            attenuation: light.attenuation,
            shadows: light.shadows,
            ..base
        });
    }
    for (light, global) in &directionals {
        out.push(LightSource {
            kind: LightKind::Directional,
            frame: beam_frame(global),
            intensity: light.irradiance,
            shadows: light.shadows,
            ..base
        });
    }
    for (light, global) in &warns {
        out.push(LightSource {
            kind: LightKind::Warn,
            position: origin.relative(global.translation()),
            frame: beam_frame(global),
            intensity: light.intensity,
            attenuation: light.attenuation,
            p: light.p,
            cos_cone: light.cone.map(f32::cos),
            smooth: light.smooth_cone.map(|(i, o)| (i.cos(), o.cos())),
            flaps: light.flaps,
            one_sided: light.one_sided,
            shadows: light.shadows,
            ..base
        });
    }
}

/// Traverse database (area lights): each emissive surface becomes `samples` one-sided Warn
/// lights with p = 1, `I_p = L_e A_k` and `f_att = 1/d^2`, stratified over its area (both
/// sides for a double-sided emitter).
pub fn sample_area_lights(
    origin: Res<WorldOrigin>,
    mut lights: ResMut<SceneLights>,
    emitters: Query<(Entity, &Mesh, &Material, &GlobalTransform, &AreaLight)>,
) {
    let lights = &mut *lights;
    lights.area.clear();
    lights.emitters.clear();
    for (entity, mesh, material, global, area_light) in &emitters {
        if !material.is_emissive() || area_light.samples == 0 {
            continue;
        }
        let emitter = AreaEmitter::new(
            (0..mesh.0.triangle_count())
                .map(|t| {
                    mesh.0
                        .triangle(t)
                        .map(|p| origin.transform_point(global, p))
                })
                .collect(),
            material.emission,
            (
                material.double_sided,
                glam::Mat3::from(global.0.matrix3).determinant() < 0.0,
            ),
            area_light.shadows,
            area_light.samples,
            Some(entity),
        );
        emitter.samples_into((0.5, 0.0), &mut lights.area);
        lights.emitters.push(emitter);
    }
    lights.area_batch =
        super::area_batch::AreaBatch::from_samples(&lights.area).filter(|b| !b.is_empty());
}

fn triangle_area(t: &[Vec3; 3]) -> f32 {
    0.5 * (t[1] - t[0]).cross(t[2] - t[0]).length()
}

/// `count` points with their face normals, stratified by area over `triangles`: sample k sits in
/// the k-th equal-area slot of the cumulative area, at a golden-ratio offset across it.
#[must_use]
pub fn area_samples(triangles: &[[Vec3; 3]], count: u32) -> Vec<(Vec3, Vec3)> {
    area_samples_rotated(triangles, count, (0.5, 0.0))
}

/// [`area_samples`] with the pattern shifted by `rotation` (the slot offset, and the offset
/// across the slot); `(0.5, 0.0)` is the fixed pattern.
#[must_use]
pub fn area_samples_rotated(
    triangles: &[[Vec3; 3]],
    count: u32,
    rotation: (f32, f32),
) -> Vec<(Vec3, Vec3)> {
    let areas: Vec<f32> = triangles.iter().map(triangle_area).collect();
    let total: f32 = areas.iter().sum();
    if total <= 0.0 || !total.is_finite() || count == 0 {
        return Vec::new();
    }
    let mut out = Vec::with_capacity(count as usize);
    let mut tri = 0usize;
    let mut below = 0.0f32;
    for k in 0..count {
        let target = ((k as f32 + rotation.0) / count as f32).min(1.0) * total;
        while tri + 1 < triangles.len() && below + areas[tri] < target {
            below += areas[tri];
            tri += 1;
        }
        let t = &triangles[tri];
        let position = slot_point(
            t,
            (target - below) / areas[tri].max(f32::MIN_POSITIVE),
            (0.5 + rotation.1 + k as f32 * 0.618_034).fract(),
        );
        let normal = unit_normal((t[1] - t[0]).cross(t[2] - t[0]));
        out.push((position, normal));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn point_light_inverse_square() {
        let light = LightSource {
            kind: LightKind::Point,
            position: Vec3::new(0.0, 2.0, 0.0),
            frame: Mat3::IDENTITY,
            intensity: Vec3::splat(8.0),
            attenuation: Attenuation::InverseSquare,
            p: 0.0,
            cos_cone: None,
            smooth: None,
            flaps: Flaps::default(),
            one_sided: false,
            shadows: false,
            emitter: None,
        };
        let inc = light.incident(Vec3::ZERO).unwrap();
        assert!((inc.attenuated_intensity - Vec3::splat(2.0)).length() < 1e-6);
        assert!((inc.to_light - Vec3::Y).length() < 1e-6);
        // At the light itself: no direction, no light (not NaN).
        assert!(light.incident(light.position).is_none());
    }

    #[test]
    fn plain_warn_fast_path_equals_the_general_form() {
        let beam = Vec3::new(0.3, -1.0, 0.2).normalize();
        let x = beam.any_orthonormal_vector();
        let plain = LightSource {
            kind: LightKind::Warn,
            position: Vec3::new(0.5, 2.0, -0.3),
            frame: Mat3::from_cols(x, beam.cross(x), beam),
            intensity: Vec3::splat(3.0),
            attenuation: Attenuation::InverseSquare,
            p: 1.0,
            cos_cone: None,
            smooth: None,
            flaps: Flaps::default(),
            one_sided: true,
            shadows: false,
            emitter: None,
        };
        // Flaps that cut nothing force the general path.
        let wide = Some([-1e9, 1e9]);
        for p in [0.0, 1.0, 7.5] {
            let a = LightSource { p, ..plain };
            let b = LightSource {
                flaps: Flaps {
                    x: wide,
                    y: wide,
                    z: wide,
                },
                ..a
            };
            for point in [
                Vec3::ZERO,
                Vec3::new(3.0, 1.0, 2.0),
                Vec3::new(0.5, 5.0, -0.3),
            ] {
                let (ia, ib) = (a.incident(point), b.incident(point));
                match (ia, ib) {
                    (Some(ia), Some(ib)) => {
                        assert!(
                            (ia.attenuated_intensity - ib.attenuated_intensity).length()
                                < 1e-5 * ib.attenuated_intensity.length()
                        )
                    }
                    (None, None) => {}
                    other => panic!("p = {p} at {point}: {other:?}"),
                }
            }
        }
    }

    #[test]
    fn area_samples_cover_the_emitter() {
        let quad = [
            [Vec3::ZERO, Vec3::X, Vec3::new(1.0, 0.0, 1.0)],
            [Vec3::ZERO, Vec3::new(1.0, 0.0, 1.0), Vec3::Z],
        ];
        let samples = area_samples(&quad, 64);
        assert_eq!(samples.len(), 64);
        let mean: Vec3 = samples.iter().map(|s| s.0).sum::<Vec3>() / 64.0;
        assert!((mean - Vec3::new(0.5, 0.0, 0.5)).length() < 0.05, "{mean}");
        for (p, _) in &samples {
            assert!(p.x >= 0.0 && p.x <= 1.0 && p.z >= 0.0 && p.z <= 1.0);
        }
    }
}
