//! The lane-parallel Phong span shader against the scalar one, lane by lane.

use bevy_ecs::entity::Entity;
use glam::Vec3;

use super::{PHONG_ATTRIBUTES, shade_phong, shade_phong_span};
use crate::batch::{BatchObject, WorldBatch};
use crate::lighting::area_batch::AreaBatch;
use crate::lighting::sources::area_sample_light;
use crate::lighting::{LightKind, LightSource, LocalModel, SceneLights};
use crate::raster::{LANES, Span};
use crate::scene::{Attenuation, Flaps, SpecularModel, View};

/// A splitmix64 stream of floats in [0, 1).
struct Stream(u64);

impl Stream {
    fn unit(&mut self) -> f32 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut x = self.0;
        x = (x ^ (x >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        x = (x ^ (x >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        ((x ^ (x >> 31)) >> 40) as f32 / (1u64 << 24) as f32
    }

    fn vec(&mut self, half: f32) -> Vec3 {
        Vec3::new(self.unit(), self.unit(), self.unit()) * (2.0 * half) - half
    }
}

/// One triangle per material: one- and double-sided, without and with a specular term
/// (Phong and halfway), and a double-sided one with no area (zero face normal).
fn world() -> WorldBatch {
    let model = |double_sided: bool, ks: f32, specular| LocalModel {
        emission: Vec3::new(0.01, 0.0, 0.02),
        ka_od: Vec3::new(0.1, 0.2, 0.15),
        kd_od: Vec3::new(0.6, 0.5, 0.4),
        ks_os: Vec3::splat(ks),
        n: 20.0,
        specular,
        double_sided,
        has_specular: ks > 0.0,
    };
    let materials = vec![
        model(false, 0.0, SpecularModel::Phong),
        model(true, 0.0, SpecularModel::Phong),
        model(false, 0.4, SpecularModel::Phong),
        model(true, 0.3, SpecularModel::Halfway),
        model(true, 0.0, SpecularModel::Phong),
    ];
    let mut positions = Vec::new();
    let mut triangles = Vec::new();
    let mut objects = Vec::new();
    for (m, corners) in [
        [Vec3::ZERO, Vec3::X, Vec3::Y],
        [Vec3::Z, Vec3::new(1.0, 1.0, 0.5), Vec3::NEG_Y],
        [Vec3::new(0.0, -1.0, 0.0), Vec3::X, Vec3::Z],
        [Vec3::NEG_X, Vec3::Y, Vec3::new(0.3, 0.2, 1.0)],
        [Vec3::ONE, Vec3::ONE * 2.0, Vec3::ONE * 3.0],
    ]
    .into_iter()
    .enumerate()
    {
        let v = positions.len() as u32;
        positions.extend(corners);
        triangles.push([v, v + 1, v + 2]);
        objects.push(BatchObject {
            entity: Entity::PLACEHOLDER,
            material: m as u32,
            vertices: v..v + 3,
            triangles: m as u32..m as u32 + 1,
            bounds: (Vec3::splat(-1.0), Vec3::splat(3.0)),
            detail: crate::scene::DetailRank::NONE,
        });
    }
    WorldBatch {
        normals: vec![Vec3::Y; positions.len()],
        positions,
        triangle_object: (0..triangles.len() as u32).collect(),
        triangles,
        objects,
        materials,
        ..WorldBatch::default()
    }
}

/// A point light and a directional one (also the textured split's test lights).
pub(crate) fn punctual() -> Vec<LightSource> {
    let light = |kind, position, frame_z: Vec3| LightSource {
        kind,
        position,
        frame: glam::Mat3::from_cols(Vec3::X, Vec3::Y, frame_z),
        intensity: Vec3::new(4.0, 3.0, 2.0),
        attenuation: Attenuation::InverseSquare,
        p: 0.0,
        cos_cone: None,
        smooth: None,
        flaps: Flaps::default(),
        one_sided: false,
        shadows: false,
        emitter: None,
    };
    vec![
        light(LightKind::Point, Vec3::new(0.5, 3.0, 1.0), Vec3::Z),
        light(
            LightKind::Directional,
            Vec3::ZERO,
            Vec3::new(0.3, -1.0, -0.2).normalize(),
        ),
    ]
}

/// Area-light samples on a square over the scene, shining down.
fn area() -> Vec<LightSource> {
    (0..9)
        .map(|k| {
            let position = Vec3::new((k % 3) as f32 - 1.0, 2.5, (k / 3) as f32 - 1.0);
            let intensity = Vec3::new(0.5, 0.4, 0.3) * (1.0 + k as f32 * 0.1);
            area_sample_light(position, Vec3::NEG_Y, intensity, false, None)
        })
        .collect()
}

/// Every light set the span shader takes apart: none, punctual only, area samples only and
/// both (the batched sum with and without punctual lights).
fn light_sets() -> Vec<(&'static str, SceneLights)> {
    let with = |punctual: Vec<LightSource>, area: Vec<LightSource>| SceneLights {
        area_batch: (!area.is_empty())
            .then(|| AreaBatch::from_samples(&area))
            .flatten(),
        punctual,
        area,
        emitters: Vec::new(),
    };
    vec![
        ("no lights", with(Vec::new(), Vec::new())),
        ("punctual", with(punctual(), Vec::new())),
        ("area", with(Vec::new(), area())),
        ("punctual and area", with(punctual(), area())),
    ]
}

/// An interpolated normal: mostly random, else one a normaliser must refuse or handle at its
/// limits (zero, infinite, NaN, underflowing or overflowing length, denormal).
fn normal(s: &mut Stream) -> Vec3 {
    let k = (s.unit() * 16.0) as u32;
    match k {
        0 => Vec3::ZERO,
        1 => Vec3::new(f32::INFINITY, 0.0, 1.0),
        2 => Vec3::new(0.0, f32::NEG_INFINITY, f32::INFINITY),
        3 => Vec3::new(f32::NAN, 0.5, 0.5),
        4 => Vec3::splat(1e-30),
        5 => Vec3::new(3e19, -2e19, 1e19),
        6 => Vec3::new(1e-40, 0.0, 0.0),
        7 => -Vec3::Y,
        _ => s.vec(1.0) * (0.1 + 3.0 * s.unit()),
    }
}

/// `shade_phong_span` gives each lane the bits `shade_phong` gives its fragment (the code
/// claims the same arithmetic per lane; checked bit for bit): random spans of every length,
/// both sides of every material, degenerate normals, every light set, two views.
#[test]
fn span_shader_gives_the_scalar_bits() {
    let world = world();
    let views = [
        View {
            eye: Vec3::new(0.2, 1.0, 4.0),
            ..View::default()
        },
        View {
            orthographic: true,
            forward: Vec3::new(0.0, -0.6, -0.8),
            ..View::default()
        },
    ];
    let mut s = Stream(15);
    let mut lit = 0;
    for (label, lights) in light_sets() {
        for view in &views {
            for k in 0..3000 {
                let mut span = Span::<PHONG_ATTRIBUTES> {
                    len: 1 + k % LANES,
                    source: k as u32 % world.triangles.len() as u32,
                    back: s.unit() < 0.4,
                    y: 7,
                    ..Span::default()
                };
                for l in 0..LANES {
                    let (p, n) = (s.vec(1.5), normal(&mut s));
                    for axis in 0..3 {
                        span.attrs[axis][l] = p[axis];
                        span.attrs[3 + axis][l] = n[axis];
                    }
                    span.view_depth[l] = 1.0 + s.unit();
                    span.x[l] = l as u32;
                }
                let ambient = Vec3::new(0.3, 0.2, 0.1) * (k % 2) as f32;
                let mut out = vec![Vec3::splat(f32::NAN); span.len];
                shade_phong_span(
                    &span,
                    view,
                    &world,
                    &lights,
                    (ambient, &Default::default(), None),
                    &mut out,
                );
                for (l, got) in out.iter().enumerate() {
                    let want = shade_phong(
                        &span.fragment(l),
                        view,
                        &world,
                        &lights,
                        (ambient, &Default::default()),
                    );
                    assert_eq!(
                        got.to_array().map(f32::to_bits),
                        want.to_array().map(f32::to_bits),
                        "{label}, span {k} lane {l}: {got} vs {want} ({span:?})"
                    );
                    lit += usize::from(want.max_element() > 0.05);
                }
            }
        }
    }
    // The comparison saw light, not only black backs and unlit scenes.
    assert!(lit > 20_000, "{lit} lit lanes");
}
