//! A small, honest physically based reference for diffuse scenes (issue 4): a path tracer over
//! the scene BVH (`foley_engine::accel::SceneBvh`), Lambertian surfaces only (`rho = pi k_d O_d`,
//! emission `L_e` from the front of one-sided surfaces and from both sides of double-sided
//! ones, the back of a one-sided surface black and absorbing), next-event estimation on the
//! emitting triangles (sampled by area) plus cosine-weighted bounces, Russian roulette after
//! three bounces. No specular, no punctual lights. Pixels are box-filtered (stratified jitter),
//! seeded per pixel: the same image for any thread count.
//!
//! It writes the linear reference as EXR and, for comparison, renders `radiosity` at the same
//! size and prints the relative L2 of the radiosity image against it.
//!
//! `cargo run --release --example path_reference -- [SCENE] [--size N] [--spp N]
//!  [--out ref.exr] [--set KEY=VALUE ...]` (defaults: cornell-box, 64, 4096, /tmp/path_reference.exr;
//! `--set` goes to the radiosity render).

use std::time::Instant;

use bevy_ecs::prelude::*;
use foley::engine::accel::{Ray, SceneBvh};
use foley::engine::batch::WorldBatch;
use foley::engine::glam::Vec3;
use foley::engine::io::image_io::write_image;
use foley::engine::io::{LoadedScene, load_scene};
use foley::engine::metrics::compare;
use foley::engine::scene::{Framebuffer, View};
use foley::pipelines::PipelineName;
use foley::pipelines::ray_trace::primary::PrimaryRays;
use foley::{RenderOptions, render_world};
use rayon::prelude::*;

/// A small, fast, seedable generator (PCG32).
struct Pcg(u64);

impl Pcg {
    fn new(seed: u64) -> Self {
        let mut p = Self(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0xDA3E_39CB_94B9_5BDB);
        p.next();
        p
    }
    fn next(&mut self) -> u32 {
        let old = self.0;
        self.0 = old
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        let x = (((old >> 18) ^ old) >> 27) as u32;
        x.rotate_right((old >> 59) as u32)
    }
    /// Uniform in [0, 1).
    fn f(&mut self) -> f32 {
        (self.next() >> 8) as f32 * (1.0 / 16_777_216.0)
    }
}

/// The scene as the tracer needs it.
struct Scene<'a> {
    batch: &'a WorldBatch,
    bvh: SceneBvh,
    /// Emitting triangles, their cumulative area, and the total.
    lights: Vec<u32>,
    cdf: Vec<f32>,
    light_area: f32,
    /// Ray offset off surfaces, metres.
    eps: f32,
}

impl Scene<'_> {
    fn corners(&self, t: u32) -> [Vec3; 3] {
        self.batch.triangles[t as usize].map(|v| self.batch.positions[v as usize])
    }

    /// Unit geometric normal (front: counter-clockwise).
    fn normal(&self, t: u32) -> Vec3 {
        let [a, b, c] = self.corners(t);
        (b - a).cross(c - a).normalize_or_zero()
    }

    /// Radiance seen along `ray` (one path).
    fn radiance(&self, mut ray: Ray, rng: &mut Pcg) -> Vec3 {
        let mut throughput = Vec3::ONE;
        let mut l = Vec3::ZERO;
        let mut skip = None;
        for depth in 0..256 {
            let Some(hit) = self.bvh.closest_hit(&ray, skip) else {
                break;
            };
            let t = hit.triangle;
            let model = self.batch.triangle_material(t);
            let mut n = self.normal(t);
            let front = n.dot(ray.direction) < 0.0;
            if !front {
                if !model.double_sided {
                    break; // The back of a one-sided surface: black, absorbs.
                }
                n = -n;
            }
            let x = ray.at(hit.t);
            // Emission counts only on the camera ray: later bounces get it by light sampling.
            if depth == 0 {
                l += throughput * model.emission;
            }
            let rho = std::f32::consts::PI * model.kd_od;
            if rho.max_element() <= 0.0 {
                break;
            }
            // Next-event estimation: one point on the emitters, by area.
            if self.light_area > 0.0 {
                let u = rng.f() * self.light_area;
                let k = self
                    .cdf
                    .partition_point(|&c| c <= u)
                    .min(self.lights.len() - 1);
                let lt = self.lights[k];
                let [a, b, c] = self.corners(lt);
                let (mut s1, mut s2) = (rng.f(), rng.f());
                if s1 + s2 > 1.0 {
                    (s1, s2) = (1.0 - s1, 1.0 - s2);
                }
                let y = a + (b - a) * s1 + (c - a) * s2;
                let mut ny = self.normal(lt);
                let w = y - x;
                let d2 = w.length_squared();
                let wn = w / d2.sqrt();
                let cos_x = n.dot(wn);
                let mut cos_y = -ny.dot(wn);
                let light = self.batch.triangle_material(lt);
                if cos_y < 0.0 && light.double_sided {
                    ny = -ny;
                    cos_y = -cos_y;
                }
                if cos_x > 0.0
                    && cos_y > 0.0
                    && self.bvh.visible(x + n * self.eps, y + ny * self.eps)
                {
                    let g = cos_x * cos_y / d2;
                    l += throughput
                        * rho
                        * std::f32::consts::FRAC_1_PI
                        * light.emission
                        * g
                        * self.light_area;
                }
            }
            // Russian roulette, then a cosine-weighted bounce (throughput times rho).
            throughput *= rho;
            if depth >= 3 {
                let p = throughput.max_element().min(0.95);
                if rng.f() >= p {
                    break;
                }
                throughput /= p;
            }
            let (r1, r2) = (rng.f(), rng.f());
            let (sin, phi) = (r1.sqrt(), std::f32::consts::TAU * r2);
            let (tx, ty) = n.any_orthonormal_pair();
            let dir = (tx * (sin * phi.cos()) + ty * (sin * phi.sin()) + n * (1.0 - r1).sqrt())
                .normalize();
            let Ok(next) = Ray::new(x + n * self.eps, dir, 0.0, f32::INFINITY) else {
                break;
            };
            ray = next;
            skip = Some(t);
        }
        l
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut scene_name = "cornell-box".to_owned();
    let (mut size, mut spp) = (64u32, 4096u32);
    let mut out = std::path::PathBuf::from("/tmp/path_reference.exr");
    let mut settings = Vec::new();
    let mut i = 0;
    while i < args.len() {
        let value = || args.get(i + 1).cloned().expect("a value after the flag");
        match args[i].as_str() {
            "--size" => size = value().parse().expect("--size N"),
            "--spp" => spp = value().parse().expect("--spp N"),
            "--out" => out = value().into(),
            "--set" => settings.push(value()),
            s => {
                scene_name = s.to_owned();
                i += 1;
                continue;
            }
        }
        i += 2;
    }
    // The world batch and view exactly as the pipelines see them (a cheap pipeline's run).
    let mut world = World::new();
    let loaded: LoadedScene = load_scene(&mut world, &scene_name).expect("scene");
    let mut o = RenderOptions::new(&scene_name, PipelineName::ZBufferFlat);
    o.width = Some(size);
    o.height = Some(size);
    let prep = render_world(world, &loaded, &o).expect("renders");
    let batch = prep.world.resource::<WorldBatch>();
    let view = *prep.world.resource::<View>();
    let start = Instant::now();
    let bvh = SceneBvh::build(batch);
    let (lo, hi) = batch
        .positions
        .iter()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(*p), hi.max(*p))
        });
    let mut lights = Vec::new();
    let mut cdf = Vec::new();
    let mut light_area = 0.0f32;
    for t in 0..batch.triangles.len() as u32 {
        if batch.triangle_material(t).emission.max_element() > 0.0 {
            let [a, b, c] = batch.triangles[t as usize].map(|v| batch.positions[v as usize]);
            light_area += 0.5 * (b - a).cross(c - a).length();
            lights.push(t);
            cdf.push(light_area);
        }
    }
    let scene = Scene {
        batch,
        bvh,
        lights,
        cdf,
        light_area,
        eps: 1e-5 * (hi - lo).max_element().max(1e-6),
    };
    let primary = PrimaryRays::new(&view);
    let strata = (spp as f32).sqrt().floor().max(1.0) as u32;
    let color: Vec<Vec3> = (0..size * size)
        .into_par_iter()
        .map(|p| {
            let (px, py) = (p % size, p / size);
            let mut rng = Pcg::new(u64::from(p) + 1);
            let mut sum = Vec3::ZERO;
            for s in 0..spp {
                // Stratified over the pixel where spp is a square, uniform for the rest.
                let (jx, jy) = if s < strata * strata {
                    (
                        ((s % strata) as f32 + rng.f()) / strata as f32,
                        ((s / strata) as f32 + rng.f()) / strata as f32,
                    )
                } else {
                    (rng.f(), rng.f())
                };
                if let Some(ray) = primary.ray(px as f32 + jx, py as f32 + jy) {
                    sum += scene.radiance(ray, &mut rng);
                }
            }
            sum / spp as f32
        })
        .collect();
    let seconds = start.elapsed().as_secs_f64();
    let fb = Framebuffer {
        width: size,
        height: size,
        color,
        display: Vec::new(),
    };
    write_image(&out, &fb).expect("write the reference (.exr or .pfm)");
    println!(
        "path reference: {scene_name} {size}x{size}, {spp} spp, {:.1} s on {} threads -> {}",
        seconds,
        rayon::current_num_threads(),
        out.display()
    );

    // The radiosity image at the same size against it.
    let mut world = World::new();
    let loaded = load_scene(&mut world, &scene_name).expect("scene");
    let mut o = RenderOptions::new(&scene_name, PipelineName::Radiosity);
    o.width = Some(size);
    o.height = Some(size);
    o.spp = 16;
    for kv in &settings {
        let (k, v) = kv.split_once('=').expect("--set KEY=VALUE");
        o.settings.insert(k.to_owned(), v.to_owned());
    }
    let r = render_world(world, &loaded, &o).expect("radiosity renders");
    let m = compare(&r.framebuffer().color, &fb.color);
    println!(
        "radiosity ({} patches, 16 spp, {:.3} s) vs path reference: rel L2 {:.4}, RMSE {:.4}",
        r.report.counts.get("patches").copied().unwrap_or(0),
        r.report.seconds,
        m.rel_l2,
        m.rmse
    );
}
