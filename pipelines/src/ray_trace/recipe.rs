//! The schedule of `raytrace` (the seed's ray-tracing pipeline: traverse database, modeling
//! transform, ray trace, display), with the BVH as its view-independent first pass.

use bevy_ecs::prelude::*;
use bevy_ecs::schedule::ScheduleLabel;
use bevy_ecs::system::SystemParam;
use foley_engine::accel::{Hit, Ray, SceneBvh, build_scene_bvh};
use foley_engine::batch::{WorldBatch, WorldOrigin, transform_to_world};
use foley_engine::display::overflow::apply_overflow_control;
use foley_engine::features::SceneFeatures;
use foley_engine::lighting::SceneLights;
use foley_engine::lighting::depth_cue::apply_depth_cue;
use foley_engine::raster::sampling::hash64;
use foley_engine::recipe::Recipe;
use foley_engine::report::{Convergence, Reference, RenderCounts};
use foley_engine::scene::{Ambient, DepthCue, Framebuffer, GlobalTransform, RenderSettings, View};
use foley_engine::shading::bumped::TangentFrames;
use foley_engine::shading::textured::{object_frames, record_texture_counts, texture_filter};
use foley_engine::stage::StageSystems::{self, *};
use glam::Vec3;

use super::TraceSettings;
use super::image::{PixelSampler, render_adaptive, render_progressive, render_stratified};
use super::primary::PrimaryRays;
use super::refraction::Media;
use super::whitted::{RayCounts, RayKinds, Tracer, TreeLimits};
use crate::zbuffer::{add_tangent_frames, add_traverse_database};

/// Schedule label of `raytrace`.
#[derive(ScheduleLabel, Debug, Clone, PartialEq, Eq, Hash)]
pub struct RayTrace;

/// The secondary rays `features` call for.
#[must_use]
pub fn ray_kinds(features: &SceneFeatures) -> RayKinds {
    RayKinds {
        shadows: features.shadows,
        reflection: features.reflective,
        transmission: features.transparent,
    }
}

/// The recipe of `raytrace` for a scene with `features`.
///
/// Shadow, reflected and refracted rays are cast inside [`trace_rays`], recursively per primary
/// ray (Whitted's ray tree), not by systems of their own: the kinds a scene does not need are
/// recorded as parts `trace_rays` skips, named as their counts.
#[must_use]
pub fn recipe(features: &SceneFeatures) -> Recipe {
    let mut r = Recipe::new(RayTrace);
    add_traverse_database(&mut r, features);
    crate::zbuffer::add_tessellation(&mut r, features, false);
    r.add(ModelingTransform, transform_to_world);
    add_tangent_frames(&mut r, features.bump_mapped, "no bump-mapped material");
    // First pass: the BVH, rebuilt only when the batch changed.
    r.add(ModelingTransform, build_scene_bvh);
    r.add(StageSystems::RayTrace, trace_rays);
    let kinds = ray_kinds(features);
    if !kinds.shadows {
        r.leave_out_part(trace_rays, "shadow_rays", "no light casts shadows");
    }
    if !kinds.reflection {
        r.leave_out_part(trace_rays, "reflected_rays", "no material has k_r > 0");
    }
    if !kinds.transmission {
        r.leave_out_part(trace_rays, "refracted_rays", "no material has k_t > 0");
    }
    r.add(Display, apply_overflow_control);
    r
}

/// What [`trace_rays`] reads and writes.
#[derive(SystemParam)]
pub struct TraceInputs<'w, 's> {
    view: Res<'w, View>,
    settings: Res<'w, RenderSettings>,
    trace: Res<'w, TraceSettings>,
    features: Option<Res<'w, SceneFeatures>>,
    cue: Option<Res<'w, DepthCue>>,
    world: Res<'w, WorldBatch>,
    bvh: Res<'w, SceneBvh>,
    lights: Res<'w, SceneLights>,
    ambient: Option<Res<'w, Ambient>>,
    reference: Option<Res<'w, Reference>>,
    convergence: ResMut<'w, Convergence>,
    counts: ResMut<'w, RenderCounts>,
    framebuffers: Query<'w, 's, &'static mut Framebuffer>,
    origin: Res<'w, WorldOrigin>,
    globals: Query<'w, 's, &'static GlobalTransform>,
    /// Present when the scene is bump-mapped.
    tangent_frames: Option<Res<'w, TangentFrames>>,
}

/// A primary ray through a pixel position, traced, depth-cued at its first hit.
struct Camera<'a> {
    seed: u64,
    rays: PrimaryRays,
    tracer: Tracer<'a>,
    cue: Option<DepthCue>,
    /// The scene has surface detail: primary rays carry differentials.
    textured: bool,
}

impl Camera<'_> {
    /// The seed of the sample at pixel position `(px, py)` (places its area-light samples).
    fn seed(&self, px: f32, py: f32) -> u64 {
        hash64(self.seed ^ hash64((u64::from(px.to_bits()) << 32) | u64::from(py.to_bits())))
    }

    /// The radiance of a primary ray whose nearest hit is `hit`, depth-cued.
    fn shade(
        &self,
        (ray, px, py): (&Ray, f32, f32),
        hit: Option<Hit>,
        seed: u64,
        counts: &mut RayCounts,
    ) -> Vec3 {
        // Ray differentials for texture footprints: the rays one pixel right and down.
        let neighbours = match (self.textured, hit) {
            (true, Some(_)) => self
                .rays
                .ray(px + 1.0, py)
                .zip(self.rays.ray(px, py + 1.0))
                .map(|(x, y)| [x, y]),
            _ => None,
        };
        let traced = self.tracer.trace_hit_with(
            ray,
            hit,
            neighbours.as_ref(),
            (0, 1.0, seed),
            Media::default(),
            counts,
        );
        match (&self.cue, traced.point) {
            (Some(cue), Some(p)) => apply_depth_cue(cue, traced.radiance, self.rays.view_depth(p)),
            _ => traced.radiance,
        }
    }
}

impl PixelSampler for Camera<'_> {
    fn sample(&self, px: f32, py: f32, counts: &mut RayCounts) -> Vec3 {
        let Some(ray) = self.rays.ray(px, py) else {
            return Vec3::ZERO;
        };
        counts.primary += 1;
        let hit = self.tracer.bvh.closest_hit(&ray, None);
        self.shade((&ray, px, py), hit, self.seed(px, py), counts)
    }

    /// The primary rays of neighbouring pixels traced as one packet.
    fn sample_batch(&self, positions: &[(f32, f32)], out: &mut [Vec3], counts: &mut RayCounts) {
        let mut rays = Vec::with_capacity(positions.len());
        let mut slots = Vec::with_capacity(positions.len());
        for (i, &(px, py)) in positions.iter().enumerate() {
            out[i] = Vec3::ZERO;
            if let Some(r) = self.rays.ray(px, py) {
                rays.push(r);
                slots.push(i);
            }
        }
        counts.primary += rays.len() as u64;
        let mut hits = vec![None; rays.len()];
        self.tracer.bvh.closest_hit_packet(&rays, None, &mut hits);
        for ((ray, hit), &i) in rays.iter().zip(hits).zip(&slots) {
            let (px, py) = positions[i];
            out[i] = self.shade((ray, px, py), hit, self.seed(px, py), counts);
        }
    }
}

/// Ray trace: every pixel of the view's framebuffer, by stratified samples, adaptive
/// supersampling or progressive refinement, casting the secondary rays the scene's
/// [`SceneFeatures`] call for (every kind without them).
pub fn trace_rays(mut inputs: TraceInputs) {
    let Some(camera) = inputs.view.camera else {
        return;
    };
    let Ok(mut fb) = inputs.framebuffers.get_mut(camera) else {
        return;
    };
    let kinds = inputs
        .features
        .as_deref()
        .map_or(RayKinds::all(), ray_kinds);
    let t = *inputs.trace;
    let tracer = Tracer::new(
        &inputs.bvh,
        &inputs.world,
        &inputs.lights,
        inputs.ambient.as_deref().map_or(Vec3::ZERO, |a| a.0),
        kinds,
        TreeLimits {
            max_depth: t.max_depth,
            min_weight: t.min_weight,
            distance_scaling: t.distance_scaling,
        },
    );
    let textured = inputs.features.as_deref().is_none_or(|f| f.textured);
    let tracer = if textured {
        record_texture_counts(&inputs.world, &mut inputs.counts);
        let frames = object_frames(&inputs.world, &inputs.origin, |e| {
            inputs.globals.get(e).ok().map(|g| g.0)
        });
        let scale = 1.0 / (inputs.settings.spp.max(1) as f32).sqrt();
        tracer.with_surface_detail(texture_filter(&inputs.settings), frames, scale)
    } else {
        tracer
    };
    let tracer = match inputs.tangent_frames.as_deref().filter(|f| f.is_built()) {
        Some(frames) if textured => tracer.with_tangent_frames(frames),
        _ => tracer,
    };
    let sampler = Camera {
        seed: inputs.settings.seed,
        rays: PrimaryRays::new(&inputs.view),
        tracer,
        cue: inputs.cue.as_deref().copied(),
        textured,
    };
    let (width, height) = (fb.width, fb.height);
    let s = &*inputs.settings;
    let counts = if s.progressive {
        let budget = s.time_budget;
        let convergence = &mut *inputs.convergence;
        let reference = inputs.reference.as_deref();
        let started = convergence.started;
        let mut step = 0u64;
        render_progressive(
            &sampler,
            (width, height),
            (s.spp, s.seed),
            &mut fb.color,
            || budget.is_none_or(|b| started.elapsed().as_secs_f64() < b),
            |_, image| {
                step += 1;
                let error = reference.and_then(|r| r.rel_l2(width, height, image));
                convergence.record(step, None, None, error);
            },
        )
    } else if t.adaptive {
        render_adaptive(
            &sampler,
            (width, height),
            t.adaptive_threshold,
            t.adaptive_depth,
            &mut fb.color,
        )
    } else {
        render_stratified(&sampler, width, s.spp, s.seed, &mut fb.color)
    };
    let c = &mut inputs.counts;
    c.set("primary_rays", counts.primary);
    c.set("shadow_rays", counts.shadow);
    c.set("reflected_rays", counts.reflected);
    c.set("refracted_rays", counts.refracted);
    c.set("depth_limited_rays", counts.depth_limited);
    c.set(
        "rays",
        counts.primary + counts.shadow + counts.reflected + counts.refracted,
    );
}
