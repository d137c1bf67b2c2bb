//! The path-traced radiance estimator (Kajiya 1986): Lambertian surfaces (`rho = pi k_d O_d`
//! times the vertex colour), emitters by next-event estimation and by the cosine-weighted bounce,
//! the two combined by the power heuristic (Veach 1995) so neither is needed alone where the
//! other is poor (a wall's edge next to an emitting wall); punctual lights by next-event
//! estimation only. The chapter's specular term `k_s O_s spec` is added to direct light only
//! (punctual lights and emitter samples); no bounce follows it, so indirect light is diffuse.
//! Russian roulette after [`ROULETTE_DEPTH`] bounces keeps the estimator unbiased.

use foley_engine::accel::{Ray, SceneBvh};
use foley_engine::batch::WorldBatch;
use foley_engine::glam::Vec3;
use foley_engine::lighting::equation::LocalModel;
use foley_engine::lighting::sources::LightSource;
use foley_engine::lighting::specular::specular_term;

use super::emitters::{Emitters, geometric_normal};
use super::rng::Pcg;

/// Bounces before Russian roulette starts.
pub const ROULETTE_DEPTH: u32 = 3;
/// A hard stop far beyond any path roulette lets live (rho <= 1 ends paths long before).
const MAX_DEPTH: u32 = 1024;

/// What the estimator reads: the scene as the pipelines see it.
pub struct PathScene<'a> {
    /// Triangles, materials and vertex colours (relative to the world origin).
    pub batch: &'a WorldBatch,
    /// The project's BVH over `batch`.
    pub bvh: &'a SceneBvh,
    /// Emitting triangles.
    pub emitters: Emitters,
    /// Point, directional and Warn lights (relative to the world origin).
    pub punctual: &'a [LightSource],
    /// The chapter's `I_a`, applied at the camera ray's hit only (`I_a k_a O_d`).
    pub ambient: Vec3,
    /// Ray offset off surfaces, metres.
    pub eps: f32,
}

/// One path's radiance, and whether the camera ray hit an emitter.
#[derive(Clone, Copy, Debug)]
pub struct PathSample {
    /// Radiance along the camera ray, W/(sr m^2).
    pub radiance: Vec3,
    /// The camera ray's first hit emits.
    pub emitter: bool,
}

fn power_heuristic(a: f32, b: f32) -> f32 {
    let (a2, b2) = (a * a, b * b);
    if a2 + b2 > 0.0 { a2 / (a2 + b2) } else { 0.0 }
}

impl PathScene<'_> {
    /// The side of triangle `t` a ray travelling along `direction` sees: its normal on that side,
    /// or `None` for the back of a one-sided surface (black and absorbing there).
    fn seen_side(&self, model: &LocalModel, t: u32, direction: Vec3) -> Option<Vec3> {
        let n = geometric_normal(self.batch, t);
        if n.dot(direction) < 0.0 {
            Some(n)
        } else if model.double_sided {
            Some(-n)
        } else {
            None
        }
    }

    /// Direct light from the punctual lights at `x`: `S f_att I_p [k_d O_d (N.L) + k_s O_s spec]`.
    fn punctual_light(&self, model: &LocalModel, kd_od: Vec3, x: Vec3, n: Vec3, v: Vec3) -> Vec3 {
        let mut sum = Vec3::ZERO;
        for light in self.punctual {
            let Some(incident) = light.incident(x) else {
                continue;
            };
            let cos = n.dot(incident.to_light);
            if cos <= 0.0 {
                continue;
            }
            let from = x + n * self.eps;
            let visible = if incident.distance.is_finite() {
                self.bvh.visible(from, light.position)
            } else {
                Ray::new(from, incident.to_light, 0.0, f32::INFINITY)
                    .is_ok_and(|ray| !self.bvh.occluded(&ray, None))
            };
            if visible {
                let mut reflected = kd_od * cos;
                if model.has_specular {
                    reflected += model.ks_os
                        * specular_term(model.specular, n, incident.to_light, v, model.n);
                }
                sum += incident.attenuated_intensity * reflected;
            }
        }
        sum
    }

    /// Next-event estimation on the emitters at `x` (one point by area), weighted against the
    /// bounce's cosine density for the diffuse part.
    fn emitter_light(
        &self,
        model: &LocalModel,
        kd_od: Vec3,
        (x, n, v): (Vec3, Vec3, Vec3),
        rng: &mut Pcg,
    ) -> Vec3 {
        if self.emitters.is_empty() {
            return Vec3::ZERO;
        }
        let s = self.emitters.sample(self.batch, rng);
        let light = self.batch.triangle_material(s.triangle);
        let w = s.position - x;
        let d2 = w.length_squared();
        if d2 <= 0.0 {
            return Vec3::ZERO;
        }
        let d = d2.sqrt();
        let l = w / d;
        let cos_x = n.dot(l);
        let mut ny = geometric_normal(self.batch, s.triangle);
        let mut cos_y = -ny.dot(l);
        if cos_y < 0.0 && light.double_sided {
            ny = -ny;
            cos_y = -cos_y;
        }
        if cos_x <= 0.0
            || cos_y <= 0.0
            || !self
                .bvh
                .visible(x + n * self.eps, s.position + ny * self.eps)
        {
            return Vec3::ZERO;
        }
        let light_pdf = self.emitters.solid_angle_pdf(d, cos_y);
        let bounce_pdf = cos_x * std::f32::consts::FRAC_1_PI;
        // E_perp = L_e cos_y / d^2 / (1 / A): the irradiance on a surface facing the sample.
        let e_perp = light.emission * (cos_y / d2 * self.emitters.area);
        let mut reflected = kd_od * cos_x * power_heuristic(light_pdf, bounce_pdf);
        if model.has_specular {
            reflected += model.ks_os * specular_term(model.specular, n, l, v, model.n);
        }
        e_perp * reflected
    }

    /// One path's estimate of the radiance along the camera ray `ray`.
    pub fn radiance(&self, mut ray: Ray, rng: &mut Pcg) -> PathSample {
        let mut throughput = Vec3::ONE;
        let mut l = Vec3::ZERO;
        let mut skip = None;
        let mut emitter = false;
        // Solid-angle density of the bounce that made `ray` (None for the camera ray).
        let mut bounce_pdf: Option<f32> = None;
        for depth in 0..MAX_DEPTH {
            let Some(hit) = self.bvh.closest_hit(&ray, skip) else {
                break;
            };
            let t = hit.triangle;
            let model = self.batch.triangle_material(t);
            let Some(n) = self.seen_side(model, t, ray.direction) else {
                break;
            };
            let x = ray.at(hit.t);
            if model.emission.max_element() > 0.0 {
                match bounce_pdf {
                    None => {
                        emitter = true;
                        l += model.emission;
                    }
                    Some(pdf) => {
                        let light_pdf = self.emitters.solid_angle_pdf(hit.t, -n.dot(ray.direction));
                        l += throughput * model.emission * power_heuristic(pdf, light_pdf);
                    }
                }
            }
            let [a, b, c] = self.batch.triangles[t as usize].map(|v| self.batch.colors[v as usize]);
            let [u, v0, w] = hit.barycentric;
            let kd_od = model.kd_od * (a * u + b * v0 + c * w);
            let v = -ray.direction;
            if depth == 0 {
                l += self.ambient * model.ka_od;
            }
            l += throughput
                * (self.punctual_light(model, kd_od, x, n, v)
                    + self.emitter_light(model, kd_od, (x, n, v), rng));
            let rho = std::f32::consts::PI * kd_od;
            if rho.max_element() <= 0.0 {
                break;
            }
            throughput *= rho;
            if depth >= ROULETTE_DEPTH {
                let p = throughput.max_element().min(0.95);
                if rng.uniform() >= p {
                    break;
                }
                throughput /= p;
            }
            let (r1, r2) = (rng.uniform(), rng.uniform());
            let (sin, phi) = (r1.sqrt(), std::f32::consts::TAU * r2);
            let cos = (1.0 - r1).sqrt();
            let (tx, ty) = n.any_orthonormal_pair();
            let dir = (tx * (sin * phi.cos()) + ty * (sin * phi.sin()) + n * cos).normalize();
            let Ok(next) = Ray::new(x + n * self.eps, dir, 0.0, f32::INFINITY) else {
                break;
            };
            bounce_pdf = Some(cos * std::f32::consts::FRAC_1_PI);
            ray = next;
            skip = Some(t);
        }
        PathSample {
            radiance: l,
            emitter,
        }
    }
}
