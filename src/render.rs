//! One render from options to image and report (DESIGN 7): load, size the cameras, compute the
//! scene's features, assemble the pipeline's schedule, run it, measure it.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

use bevy_ecs::prelude::*;
use foley_engine::batch::WorldBatch;
use foley_engine::bezier::TessellationTolerance;
use foley_engine::error::{ImageError, SceneError};
use foley_engine::features::{SceneFeatures, scene_features};
use foley_engine::io::{LoadedScene, image_io, load_scene_with};
use foley_engine::memory::{MemoryLimit, RenderSize};
use foley_engine::metrics::{
    EMITTER_RING, compare, compare_less_noise, compare_outside_emitters, outside_emitters,
};
use foley_engine::recipe::StageClock;
use foley_engine::report::{Convergence, Reference, RenderCounts, RenderReport, StageTime};
use foley_engine::scene::default_lights::spawn_default_lights;
use foley_engine::scene::precision::{check_camera_frames, precision_warnings};
use foley_engine::scene::radiometry::{check_radiometry, first_non_finite};
use foley_engine::scene::{Ambient, AreaLight, Camera, Framebuffer, RenderSettings, View};
use foley_pipelines::emitter_pixels::emitter_pixels;
use foley_pipelines::{PipelineError, PipelineName, build_recipe, configure, prepare_world};

/// Largest accepted image side, pixels.
pub const MAX_SIDE: u32 = 16384;
/// Largest accepted samples per pixel.
pub const MAX_SPP: u32 = 4096;

/// Everything that can end a render.
#[derive(Debug, thiserror::Error)]
pub enum FoleyError {
    /// The scene could not be loaded.
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// An image could not be read or written.
    #[error(transparent)]
    Image(#[from] ImageError),
    /// Unknown or unavailable pipeline.
    #[error(transparent)]
    Pipeline(#[from] PipelineError),
    /// An option is out of range.
    #[error("{0}")]
    Usage(String),
}

/// What to render and how.
#[derive(Clone, Debug)]
pub struct RenderOptions {
    /// A `.gltf`/`.glb` path or a built-in scene name.
    pub scene: String,
    /// The pipeline.
    pub pipeline: PipelineName,
    /// Image width (else the camera's).
    pub width: Option<u32>,
    /// Image height (else the camera's).
    pub height: Option<u32>,
    /// Samples per pixel.
    pub spp: u32,
    /// Jitter seed.
    pub seed: u64,
    /// Worker threads (else all cores).
    pub threads: Option<usize>,
    /// Affine (not perspective-correct) interpolation.
    pub affine: bool,
    /// A linear EXR/PFM reference for error metrics.
    pub reference: Option<PathBuf>,
    /// The reference's noise, `(A - B) / 2` of its two independent halves (same size): the
    /// error outside the emitters is reported with it taken out in quadrature too.
    pub reference_noise: Option<PathBuf>,
    /// Pipeline settings (`--set KEY=VALUE`).
    pub settings: BTreeMap<String, String>,
    /// Progressive refinement (coarse images first, each step in the convergence list).
    pub progressive: bool,
    /// Wall-seconds budget for progressive pipelines.
    pub time_budget: Option<f64>,
    /// The scene's URIs may name files outside its folder (absolute paths, `file:`, `..`).
    pub allow_outside_paths: bool,
    /// The most memory the render may use, bytes (else [`MemoryLimit::detect`]).
    pub max_memory: Option<u64>,
    /// A scene with no light gets the default rig
    /// ([`spawn_default_lights`](foley_engine::scene::default_lights::spawn_default_lights)).
    pub default_lights: bool,
}

impl RenderOptions {
    /// Defaults: the built-in Cornell box with `zbuffer-phong`, 1 spp.
    #[must_use]
    pub fn new(scene: &str, pipeline: PipelineName) -> Self {
        Self {
            scene: scene.to_owned(),
            pipeline,
            width: None,
            height: None,
            spp: 1,
            seed: 0,
            threads: None,
            affine: false,
            reference: None,
            reference_noise: None,
            settings: BTreeMap::new(),
            progressive: false,
            time_budget: None,
            allow_outside_paths: false,
            default_lights: true,
            max_memory: None,
        }
    }
}

/// A finished render: the world (holding the framebuffer) and the report.
pub struct RenderOutput {
    /// The world after the render.
    pub world: World,
    /// The camera rendered.
    pub camera: Entity,
    /// The report.
    pub report: RenderReport,
}

impl RenderOutput {
    /// The rendered framebuffer.
    #[must_use]
    pub fn framebuffer(&self) -> &Framebuffer {
        self.world
            .get::<Framebuffer>(self.camera)
            .expect("a rendered camera has a framebuffer")
    }
}

/// Settings keys every pipeline understands.
const COMMON_KEYS: &[&str] = &[
    "area_samples",
    "texture_filter",
    "tessellation_pixels",
    "tessellation_tolerance",
];

pub(crate) fn validate(opts: &RenderOptions) -> Result<(), FoleyError> {
    for (flag, v) in [("--width", opts.width), ("--height", opts.height)] {
        if let Some(v) = v
            && !(1..=MAX_SIDE).contains(&v)
        {
            return Err(FoleyError::Usage(format!(
                "{flag} {v}: must be between 1 and {MAX_SIDE}"
            )));
        }
    }
    if !(1..=MAX_SPP).contains(&opts.spp) {
        return Err(FoleyError::Usage(format!(
            "--spp {}: must be between 1 and {MAX_SPP}",
            opts.spp
        )));
    }
    if let Some(t) = opts.threads
        && !(1..=1024).contains(&t)
    {
        return Err(FoleyError::Usage(format!(
            "--threads {t}: must be between 1 and 1024"
        )));
    }
    if let Some(t) = opts.time_budget
        && !(t.is_finite() && t > 0.0 && t <= 86_400.0)
    {
        return Err(FoleyError::Usage(format!(
            "--time-budget {t}: must be a number of seconds in (0, 86400]"
        )));
    }
    let known: Vec<&str> = COMMON_KEYS
        .iter()
        .chain(opts.pipeline.setting_keys())
        .copied()
        .collect();
    for key in opts.settings.keys() {
        if !known.contains(&key.as_str()) {
            return Err(FoleyError::Usage(format!(
                "--set {key}: unknown setting for {} (known: {})",
                opts.pipeline,
                known.join(", ")
            )));
        }
    }
    Ok(())
}

/// Loads `opts.scene` and renders it.
pub fn render(opts: &RenderOptions) -> Result<RenderOutput, FoleyError> {
    validate(opts)?;
    let mut world = World::new();
    let loaded = load_scene_with(&mut world, &opts.scene, opts.allow_outside_paths)?;
    render_world(world, &loaded, opts)
}

/// Renders a world already holding a scene (loaded by
/// [`load_scene`](foley_engine::io::load_scene) or built by hand).
pub fn render_world(
    mut world: World,
    loaded: &LoadedScene,
    opts: &RenderOptions,
) -> Result<RenderOutput, FoleyError> {
    validate(opts)?;
    // DESIGN 7: `seconds` runs from the scene loaded to the image ready.
    let loaded_at = Instant::now();
    apply_options(&mut world, opts)?;
    check_radiometry(&mut world).map_err(|m| FoleyError::Usage(format!("{}: {m}", opts.scene)))?;
    check_camera_frames(&mut world)
        .map_err(|m| FoleyError::Usage(format!("{}: {m}", opts.scene)))?;
    // Before anything large is allocated: refused with one line, not aborted.
    let limit = opts
        .max_memory
        .map_or_else(MemoryLimit::detect, |bytes| MemoryLimit { bytes });
    let size = RenderSize::of(&mut world);
    limit
        .check(&size.describe(), size.bytes())
        .map_err(|m| FoleyError::Usage(format!("{}: {m}", opts.scene)))?;
    world.insert_resource(limit);
    let mut features = scene_features(&mut world);
    let mut warnings = loaded.warnings.clone();
    for warning in precision_warnings(&mut world) {
        warnings.push(format!("{}: {warning}", loaded.name));
    }
    let ambient = world
        .get_resource::<Ambient>()
        .map_or(0.0, |a| a.0.max_element());
    let unlit = features.punctual_lights() == 0 && !features.emissive && ambient <= 0.0;
    let default_lights = unlit && opts.default_lights;
    if default_lights {
        spawn_default_lights(&mut world);
        features = scene_features(&mut world);
        warnings.push(format!(
            "{}: no light (no KHR_lights_punctual light, no emissive surface, ambient 0): \
             lit by the default rig (a directional key light of pi W/m^2 from the camera's \
             upper left, I_a = 0.05); --no-default-lights keeps it black",
            loaded.name
        ));
    } else if unlit {
        warnings.push(format!(
            "{}: no light (no KHR_lights_punctual light, no emissive surface, ambient 0): the image is black",
            loaded.name
        ));
    }
    let mut recipe = build_recipe(opts.pipeline, &features)?;
    if let Some(why) = recipe
        .left_out
        .iter()
        .find(|l| l.system == "build_shadow_volumes")
        .filter(|_| features.shadow_volumes())
    {
        warnings.push(format!(
            "{}: --set shadows=volume: {} uses shadow maps ({})",
            loaded.name, opts.pipeline, why.reason
        ));
    }
    world.insert_resource(features.clone());
    prepare_world(&mut world);
    // A value the pipeline refuses in the scene (e.g. rho > 1 for radiosity) names the file.
    configure(opts.pipeline, &mut world).map_err(|e| match e {
        PipelineError::Scene(m) => PipelineError::Scene(format!("{}: {m}", opts.scene)),
        other => other,
    })?;
    recipe
        .schedule
        .initialize(&mut world)
        .map_err(|e| FoleyError::Usage(format!("schedule of {}: {e}", opts.pipeline)))?;

    // Read the reference first: a bad one should not cost a render.
    let reference = opts
        .reference
        .as_deref()
        .map(image_io::read_exr)
        .transpose()?;
    let reference_noise = match (&opts.reference_noise, &reference) {
        (Some(path), Some((width, height, _))) => {
            let (w, h, noise) = image_io::read_exr(path)?;
            if (w, h) != (*width, *height) {
                return Err(ImageError::SizeMismatch {
                    path: path.clone(),
                    expected: format!("{width}x{height} (the --reference's size)"),
                    found: format!("{w}x{h}"),
                }
                .into());
            }
            Some(noise)
        }
        (Some(_), None) => {
            return Err(FoleyError::Usage(
                "--reference-noise-image needs --reference (the mean its noise belongs to)"
                    .to_owned(),
            ));
        }
        _ => None,
    };
    if let Some((width, height, pixels)) = &reference {
        world.insert_resource(Reference {
            width: *width,
            height: *height,
            pixels: pixels.clone(),
        });
    }
    world.insert_resource(Convergence {
        started: loaded_at,
        points: Vec::new(),
    });
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.threads.unwrap_or(0))
        .build()
        .map_err(|e| FoleyError::Usage(format!("--threads: {e}")))?;
    let threads = pool.current_num_threads();
    let start = Instant::now();
    pool.install(|| recipe.run(&mut world));
    let finish = Instant::now();
    // What radiosity's first pass refused once the elements existed (a texture's rho > 1).
    if let Some(why) = world
        .get_resource::<foley_pipelines::radiosity::RadiositySolution>()
        .and_then(|s| s.refused.clone())
    {
        return Err(PipelineError::Scene(format!("{}: {why}", opts.scene)).into());
    }
    if let Some(volumes) = world.get_resource::<foley_engine::shadow::ShadowVolumes>() {
        for (light, faces) in &volumes.over_budget {
            warnings.push(format!(
                "{}: light {light}'s shadow volumes need {faces} faces, more than {}: it uses a shadow map",
                loaded.name,
                foley_engine::shadow::volumes::MAX_VOLUME_FACES
            ));
        }
    }
    if let Some(polygons) = world
        .get_resource::<foley_engine::shadow::SvbspShadows>()
        .and_then(|s| s.over_budget)
    {
        warnings.push(format!(
            "{}: --set shadows=svbsp: {polygons} polygons, more than {}: the lights use shadow maps",
            loaded.name,
            foley_engine::shadow::svbsp::MAX_SVBSP_POLYGONS
        ));
    }
    let seconds = finish.duration_since(loaded_at).as_secs_f64();

    let camera = world
        .resource::<View>()
        .camera
        .ok_or_else(|| FoleyError::Usage(format!("{}: the scene has no camera", opts.scene)))?;
    // Reading the features and assembling the schedule, then the chapter's stages.
    let mut stages = vec![StageTime {
        name: "build_schedule".to_owned(),
        seconds: start.duration_since(loaded_at).as_secs_f64(),
    }];
    // Only the stages this pipeline has systems in; an empty stage's few nanoseconds go to the
    // stage before it, so the sum stays `seconds`.
    for (stage, t) in world
        .resource::<StageClock>()
        .stage_seconds_within(start, finish)
    {
        if recipe.systems.iter().any(|(s, _)| *s == stage) {
            stages.push(StageTime {
                name: stage.name().to_owned(),
                seconds: t,
            });
        } else if let Some(last) = stages.last_mut() {
            last.seconds += t;
        }
    }
    let counts: BTreeMap<String, u64> = world
        .resource::<RenderCounts>()
        .0
        .iter()
        .map(|(k, v)| ((*k).to_owned(), *v))
        .collect();
    // An unconverged first pass is too dark (up to 82 % in a closed white room): said, not
    // silent. A time budget the user set is their choice, not a warning.
    if counts.get("radiosity_converged") == Some(&0)
        && counts.get("radiosity_time_budget") != Some(&1)
    {
        let residual = counts.get("radiosity_residual_ppm").map_or(0, |r| *r);
        let consequence = if counts.get("radiosity_ambient_estimate") == Some(&1) {
            "the energy not yet shot is shown as the ambient term, an estimate of the \
             interreflection, not the solution"
        } else {
            "the image is darker than the solution"
        };
        warnings.push(format!(
            "{}: radiosity did not converge (relative residual {:.2e} after {} iterations{}): \
             {consequence}; raise --set max_iterations or lower rho",
            loaded.name,
            residual as f64 * 1e-6,
            counts.get("iterations").map_or(0, |i| *i),
            if counts.get("radiosity_diverged") == Some(&1) {
                ", diverging"
            } else {
                ""
            },
        ));
    }
    let fb = world
        .get::<Framebuffer>(camera)
        .expect("rendered camera has a framebuffer");
    // The last guard: an image with a NaN or an infinity is never handed out as a result.
    if let Some((x, y, value)) = first_non_finite(&fb.color, fb.width) {
        return Err(FoleyError::Usage(format!(
            "{}: {} produced a non-finite pixel ({x}, {y}) = {value}; this is a bug, please \
             report it with the scene",
            opts.scene, opts.pipeline
        )));
    }
    let mut error_less_reference_noise = None;
    let (error, error_outside_emitters) = match (reference, &opts.reference) {
        (Some((w, h, pixels)), Some(path)) => {
            if (w, h) != (fb.width, fb.height) {
                return Err(ImageError::SizeMismatch {
                    path: path.clone(),
                    expected: format!("{}x{}", fb.width, fb.height),
                    found: format!("{w}x{h}"),
                }
                .into());
            }
            let outside = world.get_resource::<WorldBatch>().and_then(|batch| {
                let emitter = emitter_pixels(batch, world.resource::<View>());
                if let Some(noise) = &reference_noise
                    && emitter.len() == pixels.len()
                {
                    let keep = outside_emitters(&emitter, fb.width, EMITTER_RING);
                    error_less_reference_noise =
                        Some(compare_less_noise(&fb.color, &pixels, noise, &keep));
                }
                (emitter.len() == pixels.len())
                    .then(|| compare_outside_emitters(&fb.color, &pixels, &emitter, fb.width))
            });
            (Some(compare(&fb.color, &pixels)), outside)
        }
        _ => (None, None),
    };
    let report = RenderReport {
        pipeline: opts.pipeline.name().to_owned(),
        scene: loaded.name.clone(),
        width: fb.width,
        height: fb.height,
        spp: opts.spp,
        threads,
        seconds,
        stages,
        systems: recipe.system_names(),
        left_out: recipe.left_out.clone(),
        left_out_parts: recipe.left_out_parts.clone(),
        counts,
        convergence: world.resource::<Convergence>().points.clone(),
        error,
        error_outside_emitters,
        error_less_reference_noise,
        features: features.clone(),
        default_lights,
        warnings,
    };
    Ok(RenderOutput {
        world,
        camera,
        report,
    })
}

/// Sizes the cameras and inserts the render settings.
pub(crate) fn apply_options(world: &mut World, opts: &RenderOptions) -> Result<(), FoleyError> {
    for mut camera in world.query::<&mut Camera>().iter_mut(world) {
        let aspect = camera.aspect();
        match (opts.width, opts.height) {
            (Some(w), Some(h)) => (camera.width, camera.height) = (w, h),
            (Some(w), None) => {
                (camera.width, camera.height) =
                    (w, ((w as f32 / aspect).round() as u32).clamp(1, MAX_SIDE))
            }
            (None, Some(h)) => {
                (camera.width, camera.height) =
                    (((h as f32 * aspect).round() as u32).clamp(1, MAX_SIDE), h)
            }
            (None, None) => {}
        }
    }
    if let Some(v) = opts.settings.get("texture_filter")
        && foley_engine::texture::TextureFilter::parse(v).is_none()
    {
        return Err(FoleyError::Usage(format!(
            "--set texture_filter={v}: expected nearest, bilinear, trilinear or anisotropic"
        )));
    }
    if let Some(v) = opts.settings.get("area_samples") {
        let n: u32 = v.parse().ok().filter(|n| *n <= 65536).ok_or_else(|| {
            FoleyError::Usage(format!(
                "--set area_samples={v}: expected an integer in 0..=65536"
            ))
        })?;
        for mut area in world.query::<&mut AreaLight>().iter_mut(world) {
            area.samples = n;
        }
    }
    let positive = |key: &str| -> Result<Option<f32>, FoleyError> {
        opts.settings
            .get(key)
            .map(|v| {
                v.parse::<f32>()
                    .ok()
                    .filter(|x| x.is_finite() && *x > 0.0)
                    .ok_or_else(|| {
                        FoleyError::Usage(format!("--set {key}={v}: expected a number > 0"))
                    })
            })
            .transpose()
    };
    let defaults = TessellationTolerance::default();
    world.insert_resource(TessellationTolerance {
        pixels: positive("tessellation_pixels")?.unwrap_or(defaults.pixels),
        world: positive("tessellation_tolerance")?,
    });
    world.insert_resource(RenderSettings {
        spp: opts.spp,
        seed: opts.seed,
        affine: opts.affine,
        extra: opts.settings.clone(),
        progressive: opts.progressive,
        time_budget: opts.time_budget,
    });
    Ok(())
}

/// Whether `scene` names a built-in scene rather than a file.
#[must_use]
pub fn is_builtin(scene: &str) -> bool {
    foley_engine::io::builtin::NAMES.contains(&scene)
}

/// The features a render would see (for tools that inspect a scene).
pub fn features_of(world: &mut World) -> SceneFeatures {
    scene_features(world)
}
