//! Whitted's recursive ray tracer (Whitted 1980; the seed's pseudocode (2)-(4)):
//! `traza_RR` finds the nearest hit, `sombra_RR` evaluates the illumination equation there (the
//! same `lighting` functions the raster pipelines call) with a shadow ray per light, then adds
//! `k_r I_r` along the mirror direction and `k_t I_t` along the refracted one, recursing until
//! the depth limit or until a ray's weight in the pixel falls below a threshold (Hall and
//! Greenberg's adaptive tree depth).

use foley_engine::accel::{Hit, Ray, SceneBvh, offset_ray_origin, point_error};
use foley_engine::batch::{WorldBatch, unit_normal};
use foley_engine::lighting::{
    Incident, LightSource, SceneLights, SurfacePoint, illuminate, light_terms, unlit_intensity,
};
use foley_engine::raster::sampling::{hash64, unit};
use foley_engine::scene::TransparencyMode;
use foley_engine::shading::bumped::TangentFrames;
use foley_engine::texture::{TextureFilter, perturbed_normal, textured_model};
use glam::{Affine3A, Vec3};

use super::differentials::{Neighbours, hit_sample};

use super::refraction::{Media, reflect, refract};
use super::shadow::transmittance;

/// Which kinds of secondary ray the scene needs (DESIGN 4: left out otherwise).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RayKinds {
    /// Shadow rays (some light casts shadows).
    pub shadows: bool,
    /// Mirror rays (some material has `k_r > 0`).
    pub reflection: bool,
    /// Transmitted rays (some material has `k_t > 0`).
    pub transmission: bool,
}

impl RayKinds {
    /// Every kind.
    #[must_use]
    pub fn all() -> Self {
        Self {
            shadows: true,
            reflection: true,
            transmission: true,
        }
    }
}

/// Limits of the ray tree.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TreeLimits {
    /// Most secondary generations below a primary ray (0: primary rays only).
    pub max_depth: u32,
    /// A secondary ray whose weight in the pixel (largest channel) is below this is not cast.
    pub min_weight: f32,
    /// The seed's option: scale `I_r` and `I_t` by `min(1, 1/distance)`.
    pub distance_scaling: bool,
}

/// Rays cast, by kind.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RayCounts {
    /// Primary rays.
    pub primary: u64,
    /// Shadow rays.
    pub shadow: u64,
    /// Reflected rays.
    pub reflected: u64,
    /// Refracted (transmitted) rays.
    pub refracted: u64,
    /// Rays that stopped at the depth limit while their surface asked for more.
    pub depth_limited: u64,
}

impl RayCounts {
    /// Adds `other`.
    pub fn add(&mut self, other: &Self) {
        self.primary += other.primary;
        self.shadow += other.shadow;
        self.reflected += other.reflected;
        self.refracted += other.refracted;
        self.depth_limited += other.depth_limited;
    }
}

/// The optical coefficients of an object the tracer needs beyond the local model.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Optics {
    kr: f32,
    kt: f32,
    ot: Vec3,
    eta: f32,
    mode: TransparencyMode,
}

/// Everything a ray reads: the scene and the limits.
pub struct Tracer<'a> {
    /// The BVH.
    pub bvh: &'a SceneBvh,
    /// The world-space triangles and materials.
    pub batch: &'a WorldBatch,
    /// The lights.
    pub lights: &'a SceneLights,
    /// I_a.
    pub ambient: Vec3,
    /// Secondary rays the scene needs.
    pub kinds: RayKinds,
    /// Tree limits.
    pub limits: TreeLimits,
    optics: Vec<Optics>,
    detail: Option<SurfaceDetail>,
    /// The uv frames of bump-mapped objects (bump-mapped scenes only).
    tangent_frames: Option<&'a TangentFrames>,
}

/// How the tracer samples textures, when the scene has any.
struct SurfaceDetail {
    filter: TextureFilter,
    /// Object-from-world frames for solid textures ([`foley_engine::shading::textured::object_frames`]).
    frames: Vec<Affine3A>,
    /// Scales a primary ray's pixel differentials to one sample's share of the pixel.
    scale: f32,
}

/// What a ray brought back.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Traced {
    /// Radiance along the ray.
    pub radiance: Vec3,
    /// The nearest hit's point, if any.
    pub point: Option<Vec3>,
}

thread_local! {
    /// The area-light samples of the shading point being lit (reused, not reallocated).
    static AREA_SAMPLES: std::cell::RefCell<Vec<LightSource>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// The shadow rays of one shading point and their factors (reused between points).
#[derive(Default)]
struct ShadowScratch {
    rays: Vec<Option<Ray>>,
    /// Each contributing light's `f_att I_p` (with Warn's factor), reflected factor, and
    /// whether it casts shadows, in the equation's order.
    terms: Vec<(Vec3, Vec3, bool)>,
    factors: Vec<Vec3>,
    valid: Vec<Ray>,
    blocked: Vec<bool>,
    skips: Vec<Option<u32>>,
}

thread_local! {
    /// The shadow rays of the shading point being lit.
    static SHADOW_RAYS: std::cell::RefCell<ShadowScratch> = std::cell::RefCell::new(ShadowScratch::default());
}

/// Relative margin by which a shadow ray towards an area-light sample stops short of it (the
/// sample lies on the emitter, which must not shadow itself).
const AREA_SAMPLE_MARGIN: f32 = 1e-4;

impl<'a> Tracer<'a> {
    /// A tracer over `bvh` and `batch`.
    #[must_use]
    pub fn new(
        bvh: &'a SceneBvh,
        batch: &'a WorldBatch,
        lights: &'a SceneLights,
        ambient: Vec3,
        kinds: RayKinds,
        limits: TreeLimits,
    ) -> Self {
        let optics = batch
            .source_materials
            .iter()
            .map(|m| Optics {
                kr: m.kr.max(0.0),
                kt: m.kt.clamp(0.0, 1.0),
                ot: m.ot.max(Vec3::ZERO),
                eta: if m.eta.is_finite() && m.eta > 0.0 {
                    m.eta
                } else {
                    1.0
                },
                mode: m.transparency,
            })
            .collect();
        Self {
            bvh,
            batch,
            lights,
            ambient,
            kinds,
            limits,
            optics,
            detail: None,
            tangent_frames: None,
        }
    }

    /// Perturbs the shading normal at each hit by its material's bump or normal map, in the
    /// uv frames `frames` ([`foley_engine::shading::bumped::build_tangent_frames`]); needs
    /// [`Self::with_surface_detail`] too.
    #[must_use]
    pub fn with_tangent_frames(mut self, frames: &'a TangentFrames) -> Self {
        self.tangent_frames = Some(frames);
        self
    }

    /// Samples the materials' textures with `filter`, the footprint of a primary ray scaled by
    /// `scale` (`1/sqrt(spp)`); `frames` place solid textures.
    #[must_use]
    pub fn with_surface_detail(
        mut self,
        filter: TextureFilter,
        frames: Vec<Affine3A>,
        scale: f32,
    ) -> Self {
        self.detail = Some(SurfaceDetail {
            filter,
            frames,
            scale,
        });
        self
    }

    /// `traza_RR`: the radiance along `ray`, which left triangle `skip` (if any), at tree
    /// depth `depth` (0 for a primary ray) with weight `weight` in its pixel, inside `media`.
    ///
    /// `seed` places this ray's area-light samples (one stratified pattern per shading point,
    /// rotated by a hash of the seed), so soft shadows converge as rays per pixel grow.
    #[allow(clippy::too_many_arguments)]
    pub fn trace(
        &self,
        ray: &Ray,
        skip: Option<u32>,
        depth: u32,
        weight: f32,
        media: Media,
        seed: u64,
        counts: &mut RayCounts,
    ) -> Traced {
        let hit = self.bvh.closest_hit(ray, skip);
        self.trace_hit(ray, hit, (depth, weight, seed), media, counts)
    }

    /// [`Self::trace`] once the nearest hit of `ray` is known (found by a packet traversal,
    /// say).
    pub fn trace_hit(
        &self,
        ray: &Ray,
        hit: Option<Hit>,
        (depth, weight, seed): (u32, f32, u64),
        media: Media,
        counts: &mut RayCounts,
    ) -> Traced {
        self.trace_hit_with(ray, hit, None, (depth, weight, seed), media, counts)
    }

    /// [`Self::trace_hit`] for a ray with differentials (`neighbours`, the rays one pixel right
    /// and down), which give texture lookups their footprint.
    pub fn trace_hit_with(
        &self,
        ray: &Ray,
        hit: Option<Hit>,
        neighbours: Option<&Neighbours>,
        (depth, weight, seed): (u32, f32, u64),
        media: Media,
        counts: &mut RayCounts,
    ) -> Traced {
        match hit {
            Some(hit) => Traced {
                radiance: self.shade(ray, &hit, neighbours, (depth, weight, seed), media, counts),
                point: Some(ray.at(hit.t)),
            },
            // VALOR_FONDO: the background is black.
            None => Traced {
                radiance: Vec3::ZERO,
                point: None,
            },
        }
    }

    /// `sombra_RR`: the illumination equation at `hit`, plus the reflected and refracted rays.
    fn shade(
        &self,
        ray: &Ray,
        hit: &Hit,
        neighbours: Option<&Neighbours>,
        (depth, weight, seed): (u32, f32, u64),
        media: Media,
        counts: &mut RayCounts,
    ) -> Vec3 {
        let b = self.batch;
        let tri = hit.triangle;
        let object = b.triangle_object[tri as usize];
        let material = b.objects[object as usize].material as usize;
        let model = &b.materials[material];
        let optics = self.optics[material];
        let idx = b.triangles[tri as usize];
        let p = idx.map(|i| b.positions[i as usize]);
        let [w0, w1, w2] = hit.barycentric;
        // The point from the triangle (not origin + t d): its error bound is known.
        let position = p[0] * w0 + p[1] * w1 + p[2] * w2;
        let error = point_error(p, hit.barycentric);
        let geometric = unit_normal((p[1] - p[0]).cross(p[2] - p[0]));
        let front = geometric.dot(ray.direction) < 0.0;
        let transmissive = optics.kt > 0.0 && self.kinds.transmission;
        // One-sided surfaces seen from behind occlude and are black; a transmitting surface is
        // an interface on both sides (a closed glass object is seen from inside).
        if !front && !model.double_sided && !transmissive {
            return Vec3::ZERO;
        }
        // Texture mapping: the maps filtered over the ray's footprint fold into the model.
        let textured;
        let mut sample = None;
        let model = match &self.detail {
            Some(detail) => {
                let textures = &b.source_materials[material].textures;
                let s = hit_sample(
                    b,
                    &detail.frames,
                    tri,
                    hit.barycentric,
                    (position, geometric),
                    neighbours,
                    detail.scale,
                );
                textured = textured_model(model, textures, detail.filter, &s);
                sample = Some((detail.filter, s));
                &textured
            }
            None => model,
        };
        let n = idx.map(|i| b.normals[i as usize]);
        let mut shading = (n[0] * w0 + n[1] * w1 + n[2] * w2)
            .try_normalize()
            .unwrap_or(geometric);
        // Bump mapping: the front shading normal perturbed over the ray's footprint.
        let textures = &b.source_materials[material].textures;
        if let (Some(frames), Some((filter, s)), true) =
            (self.tangent_frames, &sample, textures.bump_mapped())
        {
            shading = perturbed_normal(
                textures.normal.as_ref(),
                textures.bump.as_ref(),
                *filter,
                &s.uv,
                shading,
                &frames.at(b, tri, hit.barycentric),
            );
        }
        let (normal, geometric_seen) = if front {
            (shading, geometric)
        } else {
            (-shading, -geometric)
        };
        let to_eye = -ray.direction;
        let point = SurfacePoint {
            position,
            normal,
            to_eye,
        };
        let shadows = self.kinds.shadows;
        let rotation = (unit(hash64(seed)), unit(hash64(seed ^ 0x5bd1_e995)));
        let lights = self.lights;
        let mut local = AREA_SAMPLES.with_borrow_mut(|area| {
            area.clear();
            for emitter in &lights.emitters {
                emitter.samples_into(rotation, area);
            }
            let all = || lights.punctual.iter().chain(area.iter());
            if !shadows {
                return illuminate(model, &point, self.ambient, all(), |_, _| Vec3::ONE);
            }
            // The shadow ray towards a light, from the point offset to the lit side (the
            // offset depends only on the side, so both are made once per point).
            let lit = offset_ray_origin(position, error, geometric_seen, geometric_seen);
            let unlit = offset_ray_origin(position, error, geometric_seen, -geometric_seen);
            let shadow_ray = |light: &LightSource, incident: &Incident| {
                let to_light = incident.to_light;
                let origin = if to_light.dot(geometric_seen) < 0.0 {
                    unlit
                } else {
                    lit
                };
                let t_max = if incident.distance.is_finite() {
                    let d = (light.position - origin).length();
                    if light.emitter.is_some() {
                        d * (1.0 - AREA_SAMPLE_MARGIN)
                    } else {
                        d
                    }
                } else {
                    f32::INFINITY
                };
                Ray::new(origin, to_light, 0.0, t_max).ok()
            };
            if self.kinds.transmission {
                // Transmittance through every occluder, one ray at a time.
                return illuminate(model, &point, self.ambient, all(), |light, incident| {
                    counts.shadow += 1;
                    shadow_ray(light, incident)
                        .map_or(Vec3::ONE, |r| transmittance(self.bvh, b, &r, tri))
                });
            }
            // Opaque occluders only: each light's term and, where it casts shadows, its shadow
            // ray are recorded in the equation's order...
            SHADOW_RAYS.with_borrow_mut(|scratch| {
                scratch.rays.clear();
                scratch.terms.clear();
                light_terms(model, &point, all(), |light, incident, reflected| {
                    if light.shadows {
                        scratch.rays.push(shadow_ray(light, incident));
                    }
                    scratch
                        .terms
                        .push((incident.attenuated_intensity, reflected, light.shadows));
                });
                counts.shadow += scratch.rays.len() as u64;
                // ...the rays are traced together (a packet: one origin, nearby directions)...
                self.occlusion_factors(scratch, tri);
                // ...and the sum reads S_i back in the same order (the same arithmetic as
                // `illuminate`, so the same bits).
                let mut next = scratch.factors.iter();
                let mut intensity = unlit_intensity(model, self.ambient);
                for &(attenuated, reflected, shadowed) in &scratch.terms {
                    let s = if shadowed {
                        next.next().copied().unwrap_or(Vec3::ONE)
                    } else {
                        Vec3::ONE
                    };
                    intensity += s * attenuated * reflected;
                }
                intensity
            })
        });
        if !front && !model.double_sided {
            // Inside a one-sided transmitting surface: it neither reflects light nor emits here.
            local = Vec3::ZERO;
        }

        let mut kr = if self.kinds.reflection {
            optics.kr
        } else {
            0.0
        };
        let mut transmitted = Vec3::ZERO;
        let mut kt_weight = Vec3::ZERO;
        let can_recurse = depth < self.limits.max_depth;
        if transmissive {
            let (direction, inner) = match optics.mode {
                TransparencyMode::Refractive => {
                    let (eta_i, eta_t, inner) = if front {
                        (media.current(), optics.eta, media.enter(object, optics.eta))
                    } else {
                        let outside = media.leave(object);
                        (optics.eta, outside.current(), outside)
                    };
                    (refract(ray.direction, normal, eta_i, eta_t), inner)
                }
                // Thin transparency: the ray goes straight on.
                _ => (Some(ray.direction), media),
            };
            kt_weight = match optics.mode {
                TransparencyMode::Interpolated | TransparencyMode::ScreenDoor => {
                    local *= 1.0 - optics.kt;
                    Vec3::splat(optics.kt)
                }
                _ => optics.kt * optics.ot,
            };
            match direction {
                // Total internal reflection: what would have been transmitted is reflected.
                None => kr += optics.kt,
                Some(d)
                    if can_recurse
                        && weight * kt_weight.max_element() >= self.limits.min_weight =>
                {
                    counts.refracted += 1;
                    let origin = offset_ray_origin(position, error, geometric_seen, d);
                    if let Ok(r) = Ray::new(origin, d, 0.0, f32::INFINITY) {
                        let child = self.trace(
                            &r,
                            Some(tri),
                            depth + 1,
                            weight * kt_weight.max_element(),
                            inner,
                            hash64(seed ^ 0x7472_616e),
                            counts,
                        );
                        transmitted = child.radiance * self.distance_factor(position, child.point);
                    }
                }
                Some(_) => counts.depth_limited += u64::from(!can_recurse),
            }
        }
        let mut reflected = Vec3::ZERO;
        if kr > 0.0 {
            if can_recurse && weight * kr >= self.limits.min_weight {
                counts.reflected += 1;
                let mut d = reflect(ray.direction, normal);
                // An interpolated normal can send the mirror ray below the surface: use the
                // geometric one then.
                if d.dot(geometric_seen) <= 0.0 {
                    d = reflect(ray.direction, geometric_seen);
                }
                let origin = offset_ray_origin(position, error, geometric_seen, d);
                if let Ok(r) = Ray::new(origin, d, 0.0, f32::INFINITY) {
                    let child = self.trace(
                        &r,
                        Some(tri),
                        depth + 1,
                        weight * kr,
                        media,
                        hash64(seed ^ 0x7265_666c),
                        counts,
                    );
                    reflected = child.radiance * self.distance_factor(position, child.point);
                }
            } else if !can_recurse {
                counts.depth_limited += 1;
            }
        }
        local + kr * reflected + kt_weight * transmitted
    }

    /// S_i (0 or 1) of each ray in `scratch.rays` into `scratch.factors`, from one packet
    /// traversal (no material transmits, so an occluder blocks wholly).
    fn occlusion_factors(&self, scratch: &mut ShadowScratch, skip: u32) {
        let ShadowScratch {
            rays,
            factors,
            valid,
            blocked,
            skips,
            ..
        } = scratch;
        valid.clear();
        valid.extend(rays.iter().flatten().copied());
        blocked.clear();
        blocked.resize(valid.len(), false);
        skips.clear();
        skips.resize(valid.len(), Some(skip));
        self.bvh.occluded_packet(valid, skips, blocked);
        let mut b = blocked.iter();
        factors.clear();
        factors.extend(rays.iter().map(|r| match r {
            Some(_) if b.next() == Some(&true) => Vec3::ZERO,
            _ => Vec3::ONE,
        }));
    }

    /// The seed's `1/distance` scaling of a secondary ray's radiance, when asked for.
    #[inline]
    fn distance_factor(&self, from: Vec3, to: Option<Vec3>) -> f32 {
        match (self.limits.distance_scaling, to) {
            (true, Some(to)) => (1.0 / (to - from).length().max(f32::MIN_POSITIVE)).min(1.0),
            _ => 1.0,
        }
    }
}
