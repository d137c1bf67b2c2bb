//! Built-in scenes: the Cornell box, the chapter's grid of Phong spheres (FvDFH Fig. 16.10) and
//! Warn's lights (FvDFH 16.1.5; Warn, "Lighting controls for synthetic images", SIGGRAPH 1983).
//!
//! Every mesh entity is `(Transform, Mesh, Material)`, every light or camera
//! `(Transform, light or Camera)`; each scene inserts `Ambient` and `Overflow`, and removes any
//! `DepthCue` (none of them is depth-cued).

use std::f32::consts::FRAC_PI_4;
use std::sync::Arc;

use bevy_ecs::prelude::*;
use glam::{Quat, Vec2, Vec3};

use super::LoadedScene;
use super::primitives::{grid_plane, uv_sphere};
use crate::error::SceneError;
use crate::scene::{
    Ambient, Attenuation, Camera, DepthCue, DirectionalLight, Flaps, Material, Mesh, MeshData,
    Overflow, PointLight, Projection, SpecularModel, Transform, TransparencyMode, WarnLight,
};
use crate::texture::{
    BumpMap, SolidKind, SolidTexture, SurfaceTextures, TexelEncoding, Texture, TextureMap,
    UvTransform,
};

/// Built-in scene names.
pub const NAMES: &[&str] = &[
    "cornell-box",
    "phong-spheres",
    "warn-lights",
    "glass-and-mirror",
    "textured-checker",
    "solid-textures",
    "bump-sphere",
    "detail-house",
    "teapot",
    "displaced-sphere",
];

/// The Cornell box as glTF (Mitsuba 3's `cornell_box()`, exported with its camera).
const CORNELL_GLTF: &[u8] = include_bytes!("../../assets/cornell.gltf");

/// Loads a built-in scene by name into `world`; `Ok(None)` if the name is not built in.
pub fn load_builtin(world: &mut World, name: &str) -> Result<Option<LoadedScene>, SceneError> {
    match name {
        "cornell-box" => {
            let mut loaded = super::gltf_import::load_gltf_slice(world, CORNELL_GLTF, name, None)?;
            loaded.name = name.to_owned();
            // The file sets no ambient or overflow: the defaults (I_a = 0, clamp) unless the
            // importer inserted its own.
            if !world.contains_resource::<Ambient>() {
                world.insert_resource(Ambient::default());
            }
            if !world.contains_resource::<Overflow>() {
                world.insert_resource(Overflow::default());
            }
            Ok(Some(loaded))
        }
        "phong-spheres" => {
            spawn_phong_spheres(
                world,
                PHONG_SPHERES_TESSELLATION.0,
                PHONG_SPHERES_TESSELLATION.1,
            );
            Ok(Some(builtin_loaded(name)))
        }
        "warn-lights" => {
            spawn_warn_lights(world);
            Ok(Some(builtin_loaded(name)))
        }
        "glass-and-mirror" => {
            spawn_glass_and_mirror(world);
            Ok(Some(builtin_loaded(name)))
        }
        "textured-checker" => {
            spawn_textured_checker(world);
            Ok(Some(builtin_loaded(name)))
        }
        "solid-textures" => {
            spawn_solid_textures(world);
            Ok(Some(builtin_loaded(name)))
        }
        "bump-sphere" => {
            spawn_bump_sphere(world);
            Ok(Some(builtin_loaded(name)))
        }
        "detail-house" => {
            super::detail_house::spawn_detail_house(world);
            Ok(Some(builtin_loaded(name)))
        }
        "teapot" => Ok(Some(super::teapot::load_teapot(world))),
        "displaced-sphere" => {
            super::displaced_sphere::spawn_displaced_sphere(world);
            Ok(Some(builtin_loaded(name)))
        }
        _ => Ok(None),
    }
}

fn builtin_loaded(name: &str) -> LoadedScene {
    LoadedScene {
        name: name.to_owned(),
        warnings: Vec::new(),
    }
}

// ---------------------------------------------------------------------------------------------
// phong-spheres

/// One sphere of the `phong-spheres` grid, for analytic tests.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PhongSphere {
    /// Centre, world space, metres.
    pub center: Vec3,
    /// Radius, metres.
    pub radius: f32,
    /// Specular coefficient k_s of its material.
    pub ks: f32,
    /// Specular exponent n of its material.
    pub n: f32,
}

/// Specular exponents n of the columns, left to right (FvDFH Fig. 16.10).
pub const PHONG_SPHERES_N: [f32; 5] = [3.0, 5.0, 10.0, 27.0, 200.0];

/// Specular coefficients k_s of the rows, top to bottom (FvDFH Fig. 16.10).
pub const PHONG_SPHERES_KS: [f32; 3] = [0.1, 0.25, 0.5];

/// Diffuse colour O_d of every sphere: one warm colour (the figure's spheres are uniform), so
/// the white specular highlight (O_s = 1) stands out from the diffuse shading in hue.
pub const PHONG_SPHERES_OD: Vec3 = Vec3::new(1.0, 0.45, 0.25);

/// Ambient coefficient k_a of every sphere (I_a = 1).
pub const PHONG_SPHERES_KA: f32 = 0.1;

/// Diffuse coefficient k_d of every sphere.
pub const PHONG_SPHERES_KD: f32 = 0.45;

/// Unit direction the directional light travels, world space: from the upper left front
/// towards the lower right back, `normalize(1, -1, -1)`. The light vector L is its reverse.
pub const PHONG_SPHERES_LIGHT_DIR: Vec3 = Vec3::new(INV_SQRT_3, -INV_SQRT_3, -INV_SQRT_3);

const INV_SQRT_3: f32 = 0.577_350_26;

/// Sphere tessellation (stacks, slices) the built-in `phong-spheres` uses.
pub const PHONG_SPHERES_TESSELLATION: (u32, u32) = (48, 64);

/// Image size (width, height) of the `phong-spheres` camera, pixels: aspect 5:3, the grid's.
pub const PHONG_SPHERES_SIZE: (u32, u32) = (640, 384);

/// Centre-to-centre spacing of the grid, metres; each sphere sits in a square cell this wide.
const PHONG_SPHERES_SPACING: f32 = 2.5;

/// Sphere radius, metres (a 0.25 m margin to each cell's edge).
const PHONG_SPHERES_RADIUS: f32 = 1.0;

/// Distance of the orthographic camera from the plane z = 0 of the sphere centres, metres.
const PHONG_SPHERES_CAMERA_Z: f32 = 10.0;

/// The 15 spheres of `phong-spheres`, row-major from the top-left: columns (x increasing)
/// take n from [`PHONG_SPHERES_N`], rows (y decreasing) k_s from [`PHONG_SPHERES_KS`]; all
/// centres lie in the plane z = 0, the grid centred on the origin.
#[must_use]
pub fn phong_spheres_layout() -> Vec<PhongSphere> {
    let mut spheres = Vec::with_capacity(PHONG_SPHERES_KS.len() * PHONG_SPHERES_N.len());
    let col_mid = 0.5 * (PHONG_SPHERES_N.len() - 1) as f32;
    let row_mid = 0.5 * (PHONG_SPHERES_KS.len() - 1) as f32;
    for (row, &ks) in PHONG_SPHERES_KS.iter().enumerate() {
        for (col, &n) in PHONG_SPHERES_N.iter().enumerate() {
            let x = (col as f32 - col_mid) * PHONG_SPHERES_SPACING;
            let y = (row_mid - row as f32) * PHONG_SPHERES_SPACING;
            spheres.push(PhongSphere {
                center: Vec3::new(x, y, 0.0),
                radius: PHONG_SPHERES_RADIUS,
                ks,
                n,
            });
        }
    }
    spheres
}

/// The material of a `phong-spheres` sphere: O_d [`PHONG_SPHERES_OD`], k_a 0.1, k_d 0.45, the
/// given k_s and n, O_s white, Phong's R.V specular, one-sided. `kr = 0`: the figure shows the
/// local model only, so the ray tracer adds no mirror reflections of the neighbours.
#[must_use]
pub fn phong_sphere_material(ks: f32, n: f32) -> Material {
    Material {
        name: format!("phong ks={ks} n={n}"),
        od: PHONG_SPHERES_OD,
        kd: PHONG_SPHERES_KD,
        ka: PHONG_SPHERES_KA,
        ks,
        n,
        os: Vec3::ONE,
        specular: SpecularModel::Phong,
        kr: 0.0,
        double_sided: false,
        ..Material::default()
    }
}

/// Spawns the whole `phong-spheres` scene with spheres of `stacks` x `slices` (see
/// [`uv_sphere`]): the 15 spheres of [`phong_spheres_layout`] sharing one unit-sphere `Mesh`
/// (each entity scaled by its radius, with its own `Material`), one `DirectionalLight` of
/// irradiance 1 along [`PHONG_SPHERES_LIGHT_DIR`] (no shadows: the figure has none), an
/// orthographic camera on +Z looking down -Z that frames the grid with a 0.25 m margin, and the
/// resources `Ambient(1)` and `Overflow::default()` (any `DepthCue` is removed).
pub fn spawn_phong_spheres(world: &mut World, stacks: u32, slices: u32) {
    let mesh = Mesh::new(uv_sphere(1.0, stacks, slices));
    for sphere in phong_spheres_layout() {
        world.spawn((
            Transform {
                scale: Vec3::splat(sphere.radius),
                ..Transform::from_translation(sphere.center)
            },
            mesh.clone(),
            phong_sphere_material(sphere.ks, sphere.n),
        ));
    }

    // A directional light shines along its local -Z; its position does not matter.
    let light_position = -10.0 * PHONG_SPHERES_LIGHT_DIR;
    world.spawn((
        Transform::looking_at(
            light_position,
            light_position + PHONG_SPHERES_LIGHT_DIR,
            Vec3::Y,
        ),
        DirectionalLight {
            irradiance: Vec3::ONE,
            shadows: false,
        },
    ));

    // Each sphere fills a square cell; the view is exactly the 5 x 3 cells.
    let ymag = 0.5 * PHONG_SPHERES_KS.len() as f32 * PHONG_SPHERES_SPACING;
    let xmag = 0.5 * PHONG_SPHERES_N.len() as f32 * PHONG_SPHERES_SPACING;
    world.spawn((
        Transform::from_translation(Vec3::new(0.0, 0.0, PHONG_SPHERES_CAMERA_Z)),
        Camera {
            projection: Projection::Orthographic {
                xmag,
                ymag,
                znear: 1.0,
                zfar: 2.0 * PHONG_SPHERES_CAMERA_Z,
            },
            width: PHONG_SPHERES_SIZE.0,
            height: PHONG_SPHERES_SIZE.1,
            order: 0,
        },
    ));

    world.insert_resource(Ambient(Vec3::ONE));
    world.insert_resource(Overflow::default());
    world.remove_resource::<DepthCue>();
}

// ---------------------------------------------------------------------------------------------
// warn-lights

/// Height of the Warn lights above the floor, metres.
pub const WARN_LIGHTS_HEIGHT: f32 = 1.5;

/// Intensity I_p on the axis of every Warn light, W/sr: with 1/d^2 the floor straight below
/// receives `I_p / h^2 = 2.67 W/m^2`, i.e. about 0.68 after `k_d O_d = 0.8 / pi`.
pub const WARN_LIGHTS_INTENSITY: f32 = 6.0;

/// Spawns `warn-lights`: an 8 m x 8 m floor (y = 0, 128 x 128 cells, so per-vertex lighting
/// resolves the pools of light) and a 8 m x 4 m back wall at z = -4, both Lambertian; five
/// Warn lights side by side along x at height [`WARN_LIGHTS_HEIGHT`], all pointing straight
/// down: p = 1, 4, 32 (the cos^p concentration), then p = 1 with a 20 degree cone, then p = 1
/// with flaps x in [-0.5, 0.5], y in [-0.3, 0.3] (light frame: x is world +X, y is world -Z).
/// Attenuation `1/d^2`, no shadows (nothing stands between the lights and the surfaces). A
/// perspective camera in front and above; `Ambient(0.02)`, `Overflow::default()`.
pub fn spawn_warn_lights(world: &mut World) {
    let floor_albedo = Vec3::splat(0.8);
    let wall_albedo = Vec3::splat(0.6);
    world.spawn((
        Transform::IDENTITY,
        Mesh::new(grid_plane(8.0, 8.0, 128, 128)),
        Material {
            name: "floor".to_owned(),
            ..Material::lambertian(floor_albedo)
        },
    ));
    // The wall: a plane turned +90 degrees about X (its +Y normal to +Z), standing on the floor.
    world.spawn((
        Transform {
            translation: Vec3::new(0.0, 2.0, -4.0),
            rotation: Quat::from_rotation_x(std::f32::consts::FRAC_PI_2),
            scale: Vec3::ONE,
        },
        Mesh::new(grid_plane(8.0, 4.0, 128, 64)),
        Material {
            name: "back wall".to_owned(),
            ..Material::lambertian(wall_albedo)
        },
    ));

    let base = WarnLight {
        intensity: Vec3::splat(WARN_LIGHTS_INTENSITY),
        p: 1.0,
        cone: None,
        smooth_cone: None,
        flaps: Flaps::default(),
        attenuation: Attenuation::InverseSquare,
        shadows: false,
        one_sided: false,
    };
    let lights = [
        WarnLight { p: 1.0, ..base },
        WarnLight { p: 4.0, ..base },
        WarnLight { p: 32.0, ..base },
        WarnLight {
            cone: Some(20f32.to_radians()),
            ..base
        },
        WarnLight {
            flaps: Flaps {
                x: Some([-0.5, 0.5]),
                y: Some([-0.3, 0.3]),
                z: None,
            },
            ..base
        },
    ];
    let spacing = 1.6;
    let mid = 0.5 * (lights.len() - 1) as f32;
    for (i, light) in lights.into_iter().enumerate() {
        let position = Vec3::new((i as f32 - mid) * spacing, WARN_LIGHTS_HEIGHT, 0.0);
        // Beam (-Z) straight down; the light's +Y towards the back wall (-Z), its +X along +X.
        world.spawn((
            Transform::looking_at(position, position - Vec3::Y, Vec3::NEG_Z),
            light,
        ));
    }

    let eye = Vec3::new(0.0, 5.0, 8.0);
    world.spawn((
        Transform::looking_at(eye, Vec3::new(0.0, 0.5, -0.5), Vec3::Y),
        Camera {
            projection: Projection::Perspective {
                yfov: FRAC_PI_4,
                znear: 0.1,
                zfar: Some(50.0),
            },
            width: 640,
            height: 400,
            order: 0,
        },
    ));

    world.insert_resource(Ambient(Vec3::splat(0.02)));
    world.insert_resource(Overflow::default());
    world.remove_resource::<DepthCue>();
}

// ---------------------------------------------------------------------------------------------
// glass-and-mirror

/// The cells of a `cells x cells` checkerboard of side `size` on y = 0 whose `(i + j) % 2`
/// equals `parity`, as one mesh.
fn checker_cells(size: f32, cells: u32, parity: u32) -> MeshData {
    let mut mesh = MeshData {
        positions: Vec::new(),
        normals: Vec::new(),
        uvs: Vec::new(),
        uvs1: Vec::new(),
        colors: Vec::new(),
        tangents: Vec::new(),
        indices: Vec::new(),
    };
    let step = size / cells as f32;
    for j in 0..cells {
        for i in 0..cells {
            if (i + j) % 2 != parity {
                continue;
            }
            let (x, z) = (i as f32 * step - 0.5 * size, j as f32 * step - 0.5 * size);
            let base = mesh.positions.len() as u32;
            for (dx, dz) in [(0.0, 0.0), (0.0, step), (step, step), (step, 0.0)] {
                mesh.positions.push(Vec3::new(x + dx, 0.0, z + dz));
                mesh.normals.push(Vec3::Y);
                mesh.uvs
                    .push(Vec2::new((x + dx) / size + 0.5, (z + dz) / size + 0.5));
            }
            mesh.indices
                .extend_from_slice(&[base, base + 1, base + 2, base, base + 2, base + 3]);
        }
    }
    mesh
}

/// Spawns `glass-and-mirror`, the Whitted scene: a checkerboard floor (8 x 8 m, 16 x 16 cells)
/// and a back wall, a mirror sphere (k_r = 0.85, almost no diffuse) and a glass sphere (k_t =
/// 0.9, eta = 1.5, a little specular and mirror reflection) side by side, one point light with
/// shadows (`1/d^2`) and a little ambient.
pub fn spawn_glass_and_mirror(world: &mut World) {
    for (parity, albedo, name) in [
        (0, Vec3::splat(0.8), "light tiles"),
        (1, Vec3::new(0.6, 0.1, 0.1), "dark tiles"),
    ] {
        world.spawn((
            Transform::IDENTITY,
            Mesh::new(checker_cells(8.0, 16, parity)),
            Material {
                name: name.to_owned(),
                ..Material::lambertian(albedo)
            },
        ));
    }
    world.spawn((
        Transform {
            translation: Vec3::new(0.0, 2.0, -4.0),
            rotation: Quat::from_rotation_x(std::f32::consts::FRAC_PI_2),
            scale: Vec3::ONE,
        },
        Mesh::new(grid_plane(8.0, 4.0, 1, 1)),
        Material {
            name: "back wall".to_owned(),
            ..Material::lambertian(Vec3::new(0.3, 0.4, 0.7))
        },
    ));
    let sphere = Mesh::new(uv_sphere(1.0, 64, 96));
    world.spawn((
        Transform::from_translation(Vec3::new(-1.2, 1.0, -0.5)),
        sphere.clone(),
        Material {
            name: "mirror".to_owned(),
            od: Vec3::ONE,
            kd: 0.02,
            ks: 0.85,
            n: 200.0,
            kr: 0.85,
            ..Material::default()
        },
    ));
    world.spawn((
        Transform::from_translation(Vec3::new(1.2, 1.0, 0.5)),
        sphere,
        Material {
            name: "glass".to_owned(),
            od: Vec3::ONE,
            kd: 0.0,
            ks: 0.1,
            n: 300.0,
            kr: 0.1,
            kt: 0.9,
            ot: Vec3::ONE,
            eta: 1.5,
            transparency: TransparencyMode::Refractive,
            ..Material::default()
        },
    ));
    world.spawn((
        Transform::from_translation(Vec3::new(2.0, 5.0, 4.0)),
        PointLight {
            intensity: Vec3::splat(60.0),
            attenuation: Attenuation::InverseSquare,
            shadows: true,
        },
    ));
    world.spawn((
        Transform::looking_at(Vec3::new(0.0, 2.2, 6.5), Vec3::new(0.0, 0.9, 0.0), Vec3::Y),
        Camera {
            projection: Projection::Perspective {
                yfov: 40f32.to_radians(),
                znear: 0.05,
                zfar: Some(100.0),
            },
            width: 512,
            height: 512,
            order: 0,
        },
    ));
    world.insert_resource(Ambient(Vec3::splat(0.03)));
    world.insert_resource(Overflow::default());
    world.remove_resource::<DepthCue>();
}

// ---------------------------------------------------------------------------------------------
// textured-checker and solid-textures (FvDFH 16.3)

/// Texels per side of the `textured-checker` texture.
pub const CHECKER_TEXELS: u32 = 64;

/// Squares per side of the `textured-checker` texture (each `CHECKER_TEXELS / 8` texels).
pub const CHECKER_SQUARES: u32 = 8;

/// Size of the `textured-checker` plane (x, z), metres, and how often the texture repeats
/// over it (`KHR_texture_transform`-style scale of the uvs).
pub const CHECKER_PLANE: (Vec2, Vec2) = (Vec2::new(16.0, 200.0), Vec2::new(4.0, 50.0));

/// The `textured-checker` texture: black and white squares, sRGB codes 0 and 255.
#[must_use]
pub fn checker_texture() -> Texture {
    let n = CHECKER_TEXELS;
    let side = n / CHECKER_SQUARES;
    let texels = (0..n * n)
        .map(|i| {
            let (x, y) = (i % n / side, i / n / side);
            let c = if (x + y).is_multiple_of(2) { 255 } else { 0 };
            [c, c, c, 255]
        })
        .collect();
    Texture::from_rgba8("checker", n, n, texels, TexelEncoding::Srgb)
}

/// A checkerboard texture on a long plane seen at a grazing angle (the textbook case for
/// footprint filtering): the near squares magnified (`magFilter` NEAREST keeps their edges),
/// the far ones many to a pixel. Lit straight from above with E = pi, so with k_d = 1/pi a
/// pixel's radiance is the texture's value (white 1, black 0).
pub fn spawn_textured_checker(world: &mut World) {
    let (size, repeats) = CHECKER_PLANE;
    let mut map = TextureMap::new(Arc::new(checker_texture()));
    map.sampler.mag_nearest = true;
    map.transform = UvTransform::new(Vec2::ZERO, 0.0, repeats);
    let mut mesh = grid_plane(size.x, size.y, 1, 1);
    // The far edge at z = -size.y + 2, the near edge just behind the camera.
    for p in &mut mesh.positions {
        p.z -= 0.5 * size.y - 2.0;
    }
    world.spawn((
        Transform::IDENTITY,
        Mesh::new(mesh),
        Material {
            name: "checker".to_owned(),
            textures: SurfaceTextures {
                base_color: Some(map),
                ..SurfaceTextures::default()
            },
            ..Material::lambertian(Vec3::ONE)
        },
    ));
    world.spawn((
        Transform::looking_at(Vec3::Y, Vec3::ZERO, Vec3::Z),
        DirectionalLight {
            irradiance: Vec3::splat(std::f32::consts::PI),
            shadows: false,
        },
    ));
    world.spawn((
        Transform::looking_at(
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::new(0.0, 0.0, -12.0),
            Vec3::Y,
        ),
        Camera {
            projection: Projection::Perspective {
                yfov: 45f32.to_radians(),
                znear: 0.05,
                zfar: None,
            },
            width: 256,
            height: 256,
            order: 0,
        },
    ));
    world.insert_resource(Ambient(Vec3::ZERO));
    world.insert_resource(Overflow::default());
    world.remove_resource::<DepthCue>();
}

/// Peachey's and Perlin's solid textures: a wood, a marble and a checker sphere on a floor,
/// a point light and a little ambient.
pub fn spawn_solid_textures(world: &mut World) {
    let solid = |kind, scale, colors| SurfaceTextures {
        solid: Some(SolidTexture {
            kind,
            scale,
            colors,
        }),
        ..SurfaceTextures::default()
    };
    let sphere = Mesh::new(uv_sphere(1.0, 64, 96));
    let materials = [
        (
            "wood",
            solid(
                SolidKind::Wood,
                0.15,
                [Vec3::new(0.30, 0.12, 0.04), Vec3::new(0.75, 0.48, 0.22)],
            ),
        ),
        (
            "marble",
            solid(
                SolidKind::Marble,
                0.6,
                [Vec3::new(0.15, 0.15, 0.2), Vec3::new(0.9, 0.9, 0.88)],
            ),
        ),
        (
            "checker",
            solid(
                SolidKind::Checker,
                0.4,
                [Vec3::new(0.8, 0.1, 0.1), Vec3::new(0.9, 0.9, 0.9)],
            ),
        ),
    ];
    for (k, (name, textures)) in materials.into_iter().enumerate() {
        world.spawn((
            Transform::from_translation(Vec3::new(2.4 * (k as f32 - 1.0), 1.0, 0.0)),
            sphere.clone(),
            Material {
                name: name.to_owned(),
                ks: 0.3,
                n: 40.0,
                textures,
                ..Material::lambertian(Vec3::ONE)
            },
        ));
    }
    world.spawn((
        Transform::IDENTITY,
        Mesh::new(grid_plane(12.0, 8.0, 1, 1)),
        Material {
            name: "floor".to_owned(),
            textures: solid(
                SolidKind::Checker,
                1.0,
                [Vec3::splat(0.2), Vec3::splat(0.6)],
            ),
            ..Material::lambertian(Vec3::ONE)
        },
    ));
    world.spawn((
        Transform::from_translation(Vec3::new(-3.0, 6.0, 5.0)),
        PointLight {
            intensity: Vec3::splat(120.0),
            attenuation: Attenuation::InverseSquare,
            shadows: true,
        },
    ));
    world.spawn((
        Transform::looking_at(Vec3::new(0.0, 3.0, 8.0), Vec3::new(0.0, 0.8, 0.0), Vec3::Y),
        Camera {
            projection: Projection::Perspective {
                yfov: 40f32.to_radians(),
                znear: 0.05,
                zfar: Some(100.0),
            },
            width: 640,
            height: 400,
            order: 0,
        },
    ));
    world.insert_resource(Ambient(Vec3::splat(0.05)));
    world.insert_resource(Overflow::default());
    world.remove_resource::<DepthCue>();
}

// ---------------------------------------------------------------------------------------------
// bump-sphere (FvDFH 16.3.3)

/// Texels (u, v) of the `bump-sphere` height map (the sphere's longitude and latitude).
pub const BUMP_SPHERE_TEXELS: (u32, u32) = (512, 256);

/// Bumps around the `bump-sphere` (along u) and from pole to pole (along v).
pub const BUMP_SPHERE_BUMPS: (u32, u32) = (24, 12);

/// Metres per unit texel of the `bump-sphere` height map: bumps 3 cm high on a 1 m sphere,
/// slopes up to about 20 degrees at the equator.
pub const BUMP_SPHERE_SCALE: f32 = 0.03;

/// Tessellation (stacks, slices) of the `bump-sphere`: two vertices per bump around the
/// equator, so Gouraud and flat shading, which perturb the normal only at vertices or once per
/// polygon, cannot show the bumps Phong shading shows per pixel.
pub const BUMP_SPHERE_TESSELLATION: (u32, u32) = (24, 48);

/// The `bump-sphere` height map: an egg crate, `0.5 + 0.5 sin(2 pi 24 u) sin(2 pi 12 v)`, in
/// linear 8-bit codes.
#[must_use]
pub fn bump_sphere_height_map() -> Texture {
    let (w, h) = BUMP_SPHERE_TEXELS;
    let (bu, bv) = BUMP_SPHERE_BUMPS;
    let texels = (0..w * h)
        .map(|i| {
            let u = ((i % w) as f32 + 0.5) / w as f32;
            let v = ((i / w) as f32 + 0.5) / h as f32;
            let t = std::f32::consts::TAU;
            let b = 0.5 + 0.5 * (t * bu as f32 * u).sin() * (t * bv as f32 * v).sin();
            let c = (255.0 * b).round().clamp(0.0, 255.0) as u8;
            [c, c, c, 255]
        })
        .collect();
    Texture::from_rgba8("bump-sphere height", w, h, texels, TexelEncoding::Linear)
}

/// Blinn's bump mapping on a sphere: an egg-crate height map over its uvs, a point light from
/// the upper left front and a specular highlight the bumps break up.
pub fn spawn_bump_sphere(world: &mut World) {
    let (stacks, slices) = BUMP_SPHERE_TESSELLATION;
    world.spawn((
        Transform::IDENTITY,
        Mesh::new(uv_sphere(1.0, stacks, slices)),
        Material {
            name: "bumpy".to_owned(),
            ks: 0.35,
            n: 40.0,
            textures: SurfaceTextures {
                bump: Some(BumpMap {
                    map: TextureMap::new(Arc::new(bump_sphere_height_map())),
                    scale: BUMP_SPHERE_SCALE,
                }),
                ..SurfaceTextures::default()
            },
            ..Material::lambertian(Vec3::new(0.85, 0.5, 0.3))
        },
    ));
    world.spawn((
        Transform::from_translation(Vec3::new(-3.0, 4.0, 5.0)),
        PointLight {
            intensity: Vec3::splat(150.0),
            attenuation: Attenuation::InverseSquare,
            shadows: false,
        },
    ));
    world.spawn((
        Transform::looking_at(Vec3::new(0.0, 0.8, 4.2), Vec3::ZERO, Vec3::Y),
        Camera {
            projection: Projection::Perspective {
                yfov: 35f32.to_radians(),
                znear: 0.05,
                zfar: Some(100.0),
            },
            width: 400,
            height: 400,
            order: 0,
        },
    ));
    world.insert_resource(Ambient(Vec3::splat(0.03)));
    world.insert_resource(Overflow::default());
    world.remove_resource::<DepthCue>();
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{GlobalTransform, propagate_transforms};
    use glam::{Mat4, Vec4};

    fn propagate(world: &mut World) {
        let mut schedule = Schedule::default();
        schedule.add_systems(propagate_transforms);
        schedule.run(world);
    }

    fn count<C: Component>(world: &mut World) -> usize {
        world.query::<&C>().iter(world).count()
    }

    fn camera(world: &mut World) -> (GlobalTransform, Camera) {
        let mut q = world.query::<(&GlobalTransform, &Camera)>();
        let cams: Vec<_> = q.iter(world).map(|(g, c)| (*g, *c)).collect();
        assert_eq!(cams.len(), 1);
        cams[0]
    }

    #[test]
    fn unknown_name_is_none() {
        let mut world = World::new();
        let before = world.entities().len();
        assert!(load_builtin(&mut world, "no-such-scene").unwrap().is_none());
        assert_eq!(world.entities().len(), before);
        assert!(!world.contains_resource::<Ambient>());
    }

    #[test]
    fn names_are_the_loadable_scenes() {
        assert_eq!(
            NAMES,
            &[
                "cornell-box",
                "phong-spheres",
                "warn-lights",
                "glass-and-mirror",
                "textured-checker",
                "solid-textures",
                "bump-sphere",
                "detail-house",
                "teapot",
                "displaced-sphere"
            ]
        );
        for name in NAMES {
            let mut world = World::new();
            let loaded = load_builtin(&mut world, name)
                .expect("loads")
                .expect("built in");
            assert_eq!(loaded.name, *name);
            assert!(count::<Mesh>(&mut world) > 0 && count::<Camera>(&mut world) == 1);
        }
    }

    #[test]
    fn glass_and_mirror_has_a_mirror_a_glass_and_a_shadowing_light() {
        let mut world = World::new();
        spawn_glass_and_mirror(&mut world);
        let materials: Vec<Material> = world.query::<&Material>().iter(&world).cloned().collect();
        assert!(materials.iter().any(|m| m.kr > 0.5 && m.kt == 0.0));
        assert!(materials.iter().any(|m| {
            m.kt > 0.5 && m.eta == 1.5 && m.transparency == TransparencyMode::Refractive
        }));
        assert!(world.query::<&PointLight>().iter(&world).all(|l| l.shadows));
    }

    #[test]
    fn phong_spheres_loads() {
        let mut world = World::new();
        let loaded = load_builtin(&mut world, "phong-spheres").unwrap().unwrap();
        assert_eq!(loaded.name, "phong-spheres");
        assert!(loaded.warnings.is_empty());
        assert_eq!(count::<Mesh>(&mut world), 15);
        assert_eq!(count::<DirectionalLight>(&mut world), 1);
        assert_eq!(count::<WarnLight>(&mut world), 0);
        assert_eq!(count::<Camera>(&mut world), 1);
        assert_eq!(world.resource::<Ambient>().0, Vec3::ONE);
        assert_eq!(*world.resource::<Overflow>(), Overflow::default());
        assert!(!world.contains_resource::<DepthCue>());

        // One mesh shared by every sphere.
        let meshes: Vec<_> = world
            .query::<&Mesh>()
            .iter(&world)
            .map(|m| m.0.clone())
            .collect();
        assert!(meshes.iter().all(|m| std::sync::Arc::ptr_eq(m, &meshes[0])));
        let (stacks, slices) = PHONG_SPHERES_TESSELLATION;
        assert_eq!(
            meshes[0].triangle_count(),
            (2 * stacks * slices - 2 * slices) as usize
        );

        propagate(&mut world);
        let mut lights = world.query::<(&GlobalTransform, &DirectionalLight)>();
        let (g, light) = lights.single(&world).unwrap();
        assert!(g.forward().abs_diff_eq(PHONG_SPHERES_LIGHT_DIR, 1e-6));
        assert_eq!(light.irradiance, Vec3::ONE);
    }

    #[test]
    fn phong_spheres_light_dir_is_unit_upper_left_front() {
        let d = PHONG_SPHERES_LIGHT_DIR;
        assert!((d.length() - 1.0).abs() < 1e-6);
        assert!(d.abs_diff_eq(Vec3::new(1.0, -1.0, -1.0).normalize(), 1e-7));
        // Light travels right, down and away from the viewer.
        assert!(d.x > 0.0 && d.y < 0.0 && d.z < 0.0);
    }

    #[test]
    fn phong_spheres_layout_is_the_figure() {
        let layout = phong_spheres_layout();
        assert_eq!(layout.len(), 15);
        for (i, s) in layout.iter().enumerate() {
            let (row, col) = (i / 5, i % 5);
            assert_eq!(s.ks, [0.1, 0.25, 0.5][row]);
            assert_eq!(s.n, [3.0, 5.0, 10.0, 27.0, 200.0][col]);
            assert_eq!(s.center.z, 0.0);
            assert!(s.radius > 0.0);
        }
        // n increases with x, k_s increases downward (with decreasing y).
        for a in &layout {
            for b in &layout {
                if a.center.y == b.center.y && a.center.x < b.center.x {
                    assert!(a.n < b.n);
                }
                if a.center.x == b.center.x && a.center.y > b.center.y {
                    assert!(a.ks < b.ks);
                }
            }
        }
        // Spheres do not overlap.
        for (i, a) in layout.iter().enumerate() {
            for b in &layout[i + 1..] {
                assert!((a.center - b.center).length() > a.radius + b.radius);
            }
        }
    }

    #[test]
    fn phong_spheres_entities_match_the_layout() {
        let mut world = World::new();
        spawn_phong_spheres(&mut world, 6, 8);
        propagate(&mut world);
        let layout = phong_spheres_layout();
        let mut q = world.query::<(&GlobalTransform, &Mesh, &Material)>();
        let mut seen = 0;
        for (g, mesh, material) in q.iter(&world) {
            assert_eq!(mesh.0.triangle_count(), 2 * 6 * 8 - 2 * 8);
            let s = layout
                .iter()
                .find(|s| (s.center - g.translation()).length() < 1e-6)
                .expect("a sphere entity at a layout centre");
            // The unit mesh scaled by the radius reaches the layout's radius.
            let top = g.0.transform_point3(Vec3::Y);
            assert!(((top - s.center).length() - s.radius).abs() < 1e-6);
            assert_eq!((material.ks, material.n), (s.ks, s.n));
            assert_eq!(material.od, PHONG_SPHERES_OD);
            assert_eq!((material.ka, material.kd), (0.1, 0.45));
            assert_eq!(material.os, Vec3::ONE);
            assert_eq!(material.specular, SpecularModel::Phong);
            assert!(!material.double_sided);
            seen += 1;
        }
        assert_eq!(seen, 15);
    }

    #[test]
    fn phong_spheres_fit_the_orthographic_view() {
        let mut world = World::new();
        spawn_phong_spheres(&mut world, 6, 8);
        propagate(&mut world);
        let (g, cam) = camera(&mut world);
        assert!(cam.is_orthographic());
        assert_eq!(cam.width * 3, cam.height * 5);
        assert!(g.forward().abs_diff_eq(Vec3::NEG_Z, 1e-6));
        let Projection::Orthographic { xmag, ymag, .. } = cam.projection else {
            unreachable!()
        };
        assert!((xmag / ymag - cam.aspect()).abs() < 1e-6);
        let clip_from_world = cam.clip_from_view() * Mat4::from(g.0.inverse());
        let mut extent = Vec3::ZERO;
        for s in phong_spheres_layout() {
            for offset in [
                Vec3::X,
                Vec3::NEG_X,
                Vec3::Y,
                Vec3::NEG_Y,
                Vec3::Z,
                Vec3::NEG_Z,
            ] {
                let p = s.center + s.radius * offset;
                let clip: Vec4 = clip_from_world * p.extend(1.0);
                let ndc = clip.truncate() / clip.w;
                assert!(ndc.x.abs() < 1.0 && ndc.y.abs() < 1.0, "{p}: {ndc}");
                assert!(ndc.z > 0.0 && ndc.z < 1.0, "{p}: depth {}", ndc.z);
                extent = extent.max(ndc.abs());
            }
        }
        // The grid fills the view but for a small margin.
        assert!(extent.x > 0.9 && extent.y > 0.85, "{extent}");
    }

    #[test]
    fn warn_lights_loads() {
        let mut world = World::new();
        let loaded = load_builtin(&mut world, "warn-lights").unwrap().unwrap();
        assert_eq!(loaded.name, "warn-lights");
        assert_eq!(count::<Mesh>(&mut world), 2);
        assert_eq!(count::<WarnLight>(&mut world), 5);
        assert_eq!(count::<DirectionalLight>(&mut world), 0);
        assert_eq!(count::<Camera>(&mut world), 1);
        assert_eq!(world.resource::<Ambient>().0, Vec3::splat(0.02));
        assert_eq!(*world.resource::<Overflow>(), Overflow::default());
        assert!(!world.contains_resource::<DepthCue>());
        let mut q = world.query::<&WarnLight>();
        let lights: Vec<WarnLight> = q.iter(&world).copied().collect();
        let mut ps: Vec<f32> = lights.iter().map(|l| l.p).collect();
        ps.sort_by(f32::total_cmp);
        assert!([1.0, 4.0, 32.0].iter().all(|p| ps.contains(p)));
        assert!(lights.iter().any(|l| {
            l.cone
                .is_some_and(|c| (c - 20f32.to_radians()).abs() < 1e-6)
        }));
        assert!(lights.iter().any(|l| l.flaps
            == Flaps {
                x: Some([-0.5, 0.5]),
                y: Some([-0.3, 0.3]),
                z: None
            }));
        assert!(
            lights
                .iter()
                .all(|l| l.attenuation == Attenuation::InverseSquare)
        );
    }

    #[test]
    fn warn_lights_hang_above_the_floor_pointing_down() {
        let mut world = World::new();
        spawn_warn_lights(&mut world);
        propagate(&mut world);
        let mut q = world.query::<(&GlobalTransform, &WarnLight)>();
        let mut xs = Vec::new();
        for (g, light) in q.iter(&world) {
            let p = g.translation();
            assert!(
                p.y > 0.0 && p.x.abs() < 4.0 && p.z.abs() < 4.0,
                "light at {p}"
            );
            assert!(g.forward().y < 0.0);
            assert!(g.forward().abs_diff_eq(Vec3::NEG_Y, 1e-6));
            // Irradiance straight below, times the floor's k_d O_d, is in the brief's range.
            let below = light.intensity.x / (p.y * p.y) * 0.8 / std::f32::consts::PI;
            assert!(
                (0.5..=1.0).contains(&below),
                "floor under the light: {below}"
            );
            // The Warn frame's x and y are the node's x and y: world +X and -Z here.
            assert!(g.0.transform_vector3(Vec3::X).abs_diff_eq(Vec3::X, 1e-6));
            assert!(
                g.0.transform_vector3(Vec3::Y)
                    .abs_diff_eq(Vec3::NEG_Z, 1e-6)
            );
            xs.push(p.x);
        }
        xs.sort_by(f32::total_cmp);
        assert!(
            xs.windows(2).all(|w| w[1] - w[0] > 1.0),
            "side by side: {xs:?}"
        );
    }

    #[test]
    fn warn_lights_surfaces_face_the_scene() {
        let mut world = World::new();
        spawn_warn_lights(&mut world);
        propagate(&mut world);
        let mut q = world.query::<(&GlobalTransform, &Mesh, &Material)>();
        for (g, mesh, material) in q.iter(&world) {
            let normal = g.0.transform_vector3(mesh.0.normals[0]).normalize();
            match material.name.as_str() {
                "floor" => assert!(normal.abs_diff_eq(Vec3::Y, 1e-6)),
                "back wall" => {
                    assert!(normal.abs_diff_eq(Vec3::Z, 1e-6));
                    // Stands on the floor at its back edge.
                    let (lo, hi) = mesh.0.positions.iter().fold(
                        (Vec3::INFINITY, Vec3::NEG_INFINITY),
                        |(lo, hi), &p| {
                            let p = g.0.transform_point3(p);
                            (lo.min(p), hi.max(p))
                        },
                    );
                    assert!(lo.abs_diff_eq(Vec3::new(-4.0, 0.0, -4.0), 1e-5), "{lo}");
                    assert!(hi.abs_diff_eq(Vec3::new(4.0, 4.0, -4.0), 1e-5), "{hi}");
                }
                other => panic!("unexpected mesh {other}"),
            }
            assert!(material.reflectance().max_element() < 1.0);
        }
    }

    #[test]
    fn warn_lights_camera_sees_the_floor_centre() {
        let mut world = World::new();
        spawn_warn_lights(&mut world);
        propagate(&mut world);
        let (g, cam) = camera(&mut world);
        let clip_from_world = cam.clip_from_view() * Mat4::from(g.0.inverse());
        for p in [
            Vec3::ZERO,
            Vec3::new(-3.7, 0.0, 0.0),
            Vec3::new(3.7, 0.0, 0.0),
            Vec3::new(0.0, 3.0, -4.0),
        ] {
            let clip: Vec4 = clip_from_world * p.extend(1.0);
            let ndc = clip.truncate() / clip.w;
            assert!(
                clip.w > 0.0 && ndc.x.abs() < 1.0 && ndc.y.abs() < 1.0,
                "{p}: {ndc}"
            );
        }
    }

    #[test]
    fn cornell_box_loads() {
        let mut world = World::new();
        let loaded = load_builtin(&mut world, "cornell-box").unwrap().unwrap();
        assert_eq!(loaded.name, "cornell-box");
        // floor, ceiling, back, green wall, red wall, two boxes, light.
        assert_eq!(count::<Mesh>(&mut world), 8);
        assert_eq!(count::<Camera>(&mut world), 1);
        assert!(world.contains_resource::<Ambient>());
        assert!(world.contains_resource::<Overflow>());
        let mut q = world.query::<&Material>();
        assert_eq!(q.iter(&world).filter(|m| m.is_emissive()).count(), 1);
        propagate(&mut world);
        let (g, cam) = camera(&mut world);
        assert!(g.translation().abs_diff_eq(Vec3::new(0.0, 0.0, 3.9), 1e-5));
        assert!(g.forward().abs_diff_eq(Vec3::NEG_Z, 1e-6));
        let Projection::Perspective { yfov, .. } = cam.projection else {
            panic!("the Cornell camera is perspective");
        };
        assert!((yfov - 0.686_048_8).abs() < 1e-5);
    }
}
