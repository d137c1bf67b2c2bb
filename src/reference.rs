//! The physically based reference of a scene file or built-in (`foley_pipelines::reference`),
//! prepared the way the pipelines see the scene and cached on disk.
//!
//! The scene is run once through `zbuffer-flat` (shadows off, one area sample: only its world
//! batch, lights and view are kept); the path tracer then renders from those. The cache key
//! hashes (FNV-1a, 64 bits) the scene file's bytes (a built-in's name), the image size, every
//! [`ReferenceSettings`] field and [`REFERENCE_VERSION`]; a hit reads `reference-KEY.exr` and
//! its `reference-KEY.json` statistics instead of rendering.

use std::path::{Path, PathBuf};

use foley_engine::batch::WorldBatch;
use foley_engine::error::ImageError;
use foley_engine::io::image_io;
use foley_engine::lighting::sources::SceneLights;
use foley_engine::scene::{Ambient, Framebuffer, View};
use foley_pipelines::reference::{
    REFERENCE_VERSION, ReferenceImage, ReferenceInput, ReferenceSettings, ReferenceStats,
    emitter_mask, reference_of,
};
use foley_pipelines::{PipelineError, PipelineName};

use crate::render::{FoleyError, RenderOptions, RenderOutput, is_builtin, render};

/// What reference to make.
#[derive(Clone, Debug)]
pub struct ReferenceOptions {
    /// Scene path or built-in name.
    pub scene: String,
    /// Image width (else the camera's).
    pub width: Option<u32>,
    /// Image height (else the camera's).
    pub height: Option<u32>,
    /// Worker threads (else all cores).
    pub threads: Option<usize>,
    /// Budget, noise target, seed.
    pub settings: ReferenceSettings,
    /// Cache folder (`None`: no cache).
    pub cache: Option<PathBuf>,
}

/// A reference and where it came from.
#[derive(Clone, Debug)]
pub struct Reference {
    /// The image and its noise figures.
    pub image: ReferenceImage,
    /// Pixels covered by an emitter, with a 1-pixel ring.
    pub mask: Vec<bool>,
    /// The cached file read or written.
    pub cache_file: Option<PathBuf>,
    /// Whether it was read from the cache.
    pub cached: bool,
}

/// The scene run through `zbuffer-flat` (shadows off, one area sample) at the given size: the
/// world batch, lights and view every pipeline starts from.
pub fn prepare(
    scene: &str,
    (width, height): (Option<u32>, Option<u32>),
    threads: Option<usize>,
) -> Result<RenderOutput, FoleyError> {
    let mut o = RenderOptions::new(scene, PipelineName::ZBufferFlat);
    o.width = width;
    o.height = height;
    o.threads = threads;
    o.settings.insert("shadows".into(), "off".into());
    o.settings.insert("area_samples".into(), "1".into());
    render(&o)
}

fn input_of<'a>(out: &'a RenderOutput, lights: &'a SceneLights) -> ReferenceInput<'a> {
    let fb = out.framebuffer();
    ReferenceInput {
        batch: out.world.resource::<WorldBatch>(),
        punctual: &lights.punctual,
        ambient: out
            .world
            .get_resource::<Ambient>()
            .map_or(Default::default(), |a| a.0),
        view: out.world.resource::<View>(),
        size: (fb.width, fb.height),
    }
}

/// The emitter mask of a prepared scene (for a reference read from a file).
#[must_use]
pub fn emitter_mask_of(out: &RenderOutput) -> Vec<bool> {
    let lights = out
        .world
        .get_resource::<SceneLights>()
        .cloned()
        .unwrap_or_default();
    let input = input_of(out, &lights);
    let bvh = foley_engine::accel::SceneBvh::build(input.batch);
    let primary = foley_pipelines::ray_trace::primary::PrimaryRays::new(input.view);
    emitter_mask(input.batch, &bvh, &primary, input.size)
}

/// Renders the reference of a prepared scene (a world built by hand goes through
/// [`render_world`](crate::render_world) with `zbuffer-flat` first).
pub fn reference_of_world(
    out: &RenderOutput,
    settings: &ReferenceSettings,
    threads: Option<usize>,
) -> Result<(ReferenceImage, Vec<bool>), FoleyError> {
    let lights = out
        .world
        .get_resource::<SceneLights>()
        .cloned()
        .unwrap_or_default();
    let input = input_of(out, &lights);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.unwrap_or(0))
        .build()
        .map_err(|e| FoleyError::Usage(format!("--threads: {e}")))?;
    Ok(pool.install(|| reference_of(&input, settings))?)
}

/// FNV-1a, 64 bits: stable across Rust versions and machines, unlike `DefaultHasher`.
fn fnv1a(bytes: &[u8], mut hash: u64) -> u64 {
    for b in bytes {
        hash ^= u64::from(*b);
        hash = hash.wrapping_mul(0x0100_0000_01b3);
    }
    hash
}

/// The cache key of a reference: the scene's bytes (or built-in name), the size, the settings
/// and the estimator's version.
pub fn cache_key(
    scene: &str,
    size: (u32, u32),
    settings: &ReferenceSettings,
) -> Result<u64, FoleyError> {
    let mut h = 0xcbf2_9ce4_8422_2325;
    if is_builtin(scene) {
        h = fnv1a(b"builtin:", h);
        h = fnv1a(scene.as_bytes(), h);
    } else {
        let bytes = std::fs::read(scene).map_err(|e| {
            FoleyError::Image(ImageError::Read {
                path: PathBuf::from(scene),
                message: e.to_string(),
            })
        })?;
        h = fnv1a(&bytes, h);
    }
    let fields = format!(
        "v{REFERENCE_VERSION} {}x{} s{} n{} f{} m{} seed{}",
        size.0,
        size.1,
        settings.seconds,
        settings.target_noise,
        settings.first_pass_spp,
        settings.max_spp,
        settings.seed
    );
    Ok(fnv1a(fields.as_bytes(), h))
}

fn write_error(path: &Path, e: impl ToString) -> FoleyError {
    FoleyError::Image(ImageError::Write {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

/// The reference of `opts.scene`, from the cache when it holds one with the same key.
pub fn reference(opts: &ReferenceOptions) -> Result<Reference, FoleyError> {
    let prepared = prepare(&opts.scene, (opts.width, opts.height), opts.threads)?;
    let fb = prepared.framebuffer();
    let size = (fb.width, fb.height);
    let files = match &opts.cache {
        Some(dir) => {
            let key = cache_key(&opts.scene, size, &opts.settings)?;
            Some((
                dir.join(format!("reference-{key:016x}.exr")),
                dir.join(format!("reference-{key:016x}.json")),
            ))
        }
        None => None,
    };
    if let Some((exr, json)) = &files
        && let Ok(text) = std::fs::read_to_string(json)
        && let Ok(stats) = serde_json::from_str::<ReferenceStats>(&text)
        && let Ok((w, h, color)) = image_io::read_exr(exr)
        && (w, h) == size
    {
        let pixels = color.len();
        return Ok(Reference {
            image: ReferenceImage {
                width: w,
                height: h,
                color,
                standard_error: vec![f32::NAN; pixels],
                stats,
            },
            mask: emitter_mask_of(&prepared),
            cache_file: Some(exr.clone()),
            cached: true,
        });
    }
    let (image, mask) =
        reference_of_world(&prepared, &opts.settings, opts.threads).map_err(|e| match e {
            FoleyError::Pipeline(PipelineError::Scene(m)) => {
                FoleyError::Pipeline(PipelineError::Scene(format!("{}: {m}", opts.scene)))
            }
            other => other,
        })?;
    if let Some((exr, json)) = &files {
        if let Some(dir) = exr.parent() {
            std::fs::create_dir_all(dir).map_err(|e| write_error(dir, e))?;
        }
        let fb = Framebuffer {
            width: image.width,
            height: image.height,
            color: image.color.clone(),
            display: Vec::new(),
        };
        image_io::write_exr(exr, &fb)?;
        let text = serde_json::to_string_pretty(&image.stats).expect("the stats serialise");
        std::fs::write(json, text).map_err(|e| write_error(json, e))?;
    }
    Ok(Reference {
        image,
        mask,
        cache_file: files.map(|(exr, _)| exr),
        cached: false,
    })
}
