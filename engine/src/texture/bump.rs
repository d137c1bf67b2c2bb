//! Bump mapping (FvDFH 16.3.3; Blinn 1978, "Simulation of wrinkled surfaces") and glTF's
//! tangent-space normal maps: the shading normal perturbed at a shaded point, before the
//! illumination equation runs with it. Neither moves the surface: silhouettes and shadows stay
//! those of the smooth polygons.
//!
//! **Blinn's bump.** The height B(u, v) (metres, `scale` times the map's red channel) displaces
//! the point `P(u, v)` along its normal, `P' = P + B N / |N|` with `N = P_u x P_v`; to first
//! order the displaced normal is the seed's
//! `N' = N + (B_u (N x P_v) - B_v (N x P_u)) / |N|`.
//! With an interpolated unit shading normal n in place of `N / |N|`:
//!
//! `n' ∝ n + s (B_u (n x P_v) - B_v (n x P_u)) / |P_u x P_v|`, `s = sign(n . (P_u x P_v))`,
//!
//! which does not depend on the uv scale (P_u grows as B_u shrinks). **Sign convention:** B is
//! measured along the outward normal n (a larger B stands out of the surface) and the normal
//! tilts away from rising height, towards `-grad B`, exactly as the normal of the displaced
//! surface does. Blinn writes the formula for `N = P_u x P_v`; the factor s keeps it right when
//! the uv frame is left-handed about n. That is glTF's usual case: v runs down the image, so a
//! quad textured upright has `P_u x P_v = -n`.
//!
//! B_u and B_v come from the *filtered* map: central differences of footprint-filtered lookups
//! ([`super::footprint`]) half a footprint (at least one texel) either side, so the gradient is
//! that of the map as seen at the pixel's scale and minified bumps fade instead of aliasing.
//!
//! **Normal maps** (glTF `normalTexture`): the texel `c` gives the tangent-space normal
//! `normalize((2c - 1) (scale, scale, 1))` in the frame tangent T (along +u), bitangent
//! `B = w (n x T)` (glTF's `TANGENT.w`, up the image) and n.

use glam::{Vec2, Vec3, Vec4};

use super::{Footprint, TextureFilter, TextureMap};

/// Blinn's height map (`extras.foley.bump {texture, scale}`): B = `scale` x the red channel.
#[derive(Clone, Debug, PartialEq)]
pub struct BumpMap {
    /// The height texture (linear).
    pub map: TextureMap,
    /// Metres per unit texel value (any finite value; negative digs in).
    pub scale: f32,
}

/// A glTF tangent-space normal map (`normalTexture` with its `scale`).
#[derive(Clone, Debug, PartialEq)]
pub struct NormalMap {
    /// The normal texture (linear).
    pub map: TextureMap,
    /// Scales the tangent-space x and y (glTF `normalTexture.scale`, default 1).
    pub scale: f32,
}

/// The surface's frame at a shaded point, for bump and normal mapping.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TangentFrame {
    /// dP/du, world metres per unit u (zero where the uvs are degenerate).
    pub dp_du: Vec3,
    /// dP/dv, world metres per unit v.
    pub dp_dv: Vec3,
    /// Unit tangent along +u with the bitangent's sign in w (glTF `TANGENT`, or MikkTSpace);
    /// zero where the mesh has none ([`TangentFrame::tangent_or_derived`] makes one).
    pub tangent: Vec4,
}

impl TangentFrame {
    /// The tangent, or without one the tangent from `dp_du` with the sign that points the
    /// bitangent up the image (`-dp_dv`), as glTF's convention has it.
    #[must_use]
    pub fn tangent_or_derived(&self, n: Vec3) -> Vec4 {
        if self.tangent.truncate().length_squared() > 0.0 {
            return self.tangent;
        }
        let w = if n.cross(self.dp_du).dot(self.dp_dv) <= 0.0 {
            1.0
        } else {
            -1.0
        };
        self.dp_du.normalize_or_zero().extend(w)
    }
}

/// dP/du and dP/dv of the triangle with corners `p` and texture coordinates `uv` (its affine uv
/// parametrisation solved for), or `None` when the uvs are degenerate (collinear or repeated).
#[must_use]
#[inline]
pub fn uv_derivatives(p: [Vec3; 3], uv: [Vec2; 3]) -> Option<(Vec3, Vec3)> {
    let (e1, e2) = (p[1] - p[0], p[2] - p[0]);
    let (d1, d2) = (uv[1] - uv[0], uv[2] - uv[0]);
    let det = d1.x * d2.y - d1.y * d2.x;
    // e1 = P_u d1.x + P_v d1.y and e2 = P_u d2.x + P_v d2.y, solved for P_u and P_v.
    let dp_du = (e1 * d2.y - e2 * d1.y) / det;
    let dp_dv = (e2 * d1.x - e1 * d2.x) / det;
    (det.abs() > f32::MIN_POSITIVE && dp_du.is_finite() && dp_dv.is_finite())
        .then_some((dp_du, dp_dv))
}

/// (B_u, B_v): the height gradient in metres per unit u and v of the mesh's uvs, from central
/// differences of the filtered map half the footprint (at least one texel) either side.
#[must_use]
#[inline]
pub fn height_gradient(bump: &BumpMap, filter: TextureFilter, sets: &[Footprint; 2]) -> Vec2 {
    let set = usize::from(bump.map.tex_coord.min(1));
    let f = sets[set];
    let (w, h) = bump.map.texture.size();
    // One texel in the mesh's uvs (the map's transform may scale them).
    let t = &bump.map.transform;
    let texel_u = 1.0 / (w as f32 * t.vector(Vec2::X).length().max(1e-12));
    let texel_v = 1.0 / (h as f32 * t.vector(Vec2::Y).length().max(1e-12));
    let du = (0.5 * (f.ddx.x.abs() + f.ddy.x.abs())).max(texel_u);
    let dv = (0.5 * (f.ddx.y.abs() + f.ddy.y.abs())).max(texel_v);
    let height = |offset: Vec2| {
        let mut s = *sets;
        s[set].uv += offset;
        bump.map.sample(filter, &s).x
    };
    let b_u = (height(Vec2::new(du, 0.0)) - height(Vec2::new(-du, 0.0))) / (2.0 * du);
    let b_v = (height(Vec2::new(0.0, dv)) - height(Vec2::new(0.0, -dv))) / (2.0 * dv);
    let g = bump.scale * Vec2::new(b_u, b_v);
    if g.is_finite() { g } else { Vec2::ZERO }
}

/// Blinn's perturbed unit normal for the unit shading normal `n`, the uv derivatives and the
/// height gradient `(B_u, B_v)` (see the module docs for the formula and its sign); `n` itself
/// where the uvs are degenerate.
#[must_use]
#[inline]
pub fn blinn_normal(n: Vec3, dp_du: Vec3, dp_dv: Vec3, gradient: Vec2) -> Vec3 {
    if gradient == Vec2::ZERO {
        return n;
    }
    // Scaled by their largest component k first, so the cross product of a scene 1e10 m
    // across does not overflow: (n x P_v) / |P_u x P_v| = k (n x P_v/k) / |P_u/k x P_v/k|.
    let k = dp_du.abs().max_element().max(dp_dv.abs().max_element());
    if !(k > 0.0 && k.is_finite()) {
        return n;
    }
    let (dp_du, dp_dv) = (dp_du / k, dp_dv / k);
    let cross = dp_du.cross(dp_dv);
    let area = cross.length();
    if !(area > f32::MIN_POSITIVE && area.is_finite()) {
        return n;
    }
    let s = if n.dot(cross) < 0.0 { -1.0 } else { 1.0 };
    let d = (gradient.x * n.cross(dp_dv) - gradient.y * n.cross(dp_du)) * (s / (k * area));
    (n + d).try_normalize().unwrap_or(n)
}

/// The normal map's tangent-space normal at the footprint: `(2c - 1) (scale, scale, 1)`
/// (not normalised; [`normal_mapped`] normalises).
#[must_use]
#[inline]
pub fn tangent_space_normal(map: &NormalMap, filter: TextureFilter, sets: &[Footprint; 2]) -> Vec3 {
    let c = map.map.sample(filter, sets).truncate();
    (2.0 * c - Vec3::ONE) * Vec3::new(map.scale, map.scale, 1.0)
}

/// The unit normal `t` (tangent space) takes in the frame of the unit normal `n` and `tangent`
/// (xyz along +u, orthogonalised against n here; w the bitangent's sign); `n` where the
/// tangent is parallel to n or `t` is zero.
#[must_use]
#[inline]
pub fn normal_mapped(n: Vec3, tangent: Vec4, t: Vec3) -> Vec3 {
    let along = tangent.truncate();
    let Some(tangent_n) = (along - n * n.dot(along)).try_normalize() else {
        return n;
    };
    let sign = if tangent.w < 0.0 { -1.0 } else { 1.0 };
    let bitangent = sign * n.cross(tangent_n);
    (t.x * tangent_n + t.y * bitangent + t.z * n)
        .try_normalize()
        .unwrap_or(n)
}

/// The shading normal at a point with `frame`, after the material's normal map and then its
/// bump map (either may be absent): `n` unchanged when both are.
#[must_use]
#[inline]
pub fn perturbed_normal(
    normal: Option<&NormalMap>,
    bump: Option<&BumpMap>,
    filter: TextureFilter,
    sets: &[Footprint; 2],
    n: Vec3,
    frame: &TangentFrame,
) -> Vec3 {
    let mut n = n;
    if let Some(map) = normal {
        let t = tangent_space_normal(map, filter, sets);
        n = normal_mapped(n, frame.tangent_or_derived(n), t);
    }
    if let Some(bump) = bump {
        let g = height_gradient(bump, filter, sets);
        n = blinn_normal(n, frame.dp_du, frame.dp_dv, g);
    }
    n
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use super::*;
    use crate::texture::{TexelEncoding, Texture, Wrap};

    /// A 256 x 1 linear ramp along u, codes 0..=255 (B = scale x / 255 at texel x).
    fn ramp_map() -> TextureMap {
        let texels = (0..256u32).map(|x| [x as u8, 0, 0, 255]).collect();
        let mut map = TextureMap::new(Arc::new(Texture::from_rgba8(
            "ramp",
            256,
            1,
            texels,
            TexelEncoding::Linear,
        )));
        map.sampler.wrap_s = Wrap::ClampToEdge;
        map
    }

    fn point(uv: Vec2) -> [Footprint; 2] {
        let f = Footprint {
            uv,
            ..Footprint::default()
        };
        [f; 2]
    }

    #[test]
    fn blinn_matches_the_displaced_surface_normal() {
        // The plane z = 0, P = (u, v, 0) scaled by 2 m per unit uv; B = a x (x in metres).
        let (dp_du, dp_dv) = (Vec3::X * 2.0, Vec3::Y * 2.0);
        let a = 0.3;
        // B_u = dB/du = a dx/du.
        let g = Vec2::new(a * 2.0, 0.0);
        let n = blinn_normal(Vec3::Z, dp_du, dp_dv, g);
        let expected = Vec3::new(-a, 0.0, 1.0).normalize();
        assert!(n.abs_diff_eq(expected, 1e-6), "{n}");
        // The same surface with v running the other way (glTF's image rows): same normal.
        let n = blinn_normal(Vec3::Z, dp_du, -dp_dv, g);
        assert!(n.abs_diff_eq(expected, 1e-6), "{n}");
        // Along v: B = a y.
        let n = blinn_normal(Vec3::Z, dp_du, -dp_dv, Vec2::new(0.0, -a * 2.0));
        assert!(n.abs_diff_eq(Vec3::new(0.0, -a, 1.0).normalize(), 1e-6));
        // A plane 1e12 m across per unit uv: the same tilt (no overflow in P_u x P_v).
        let big = 1e12;
        let n = blinn_normal(Vec3::Z, dp_du * big, dp_dv * big, g * big);
        assert!(n.abs_diff_eq(expected, 1e-6), "{n}");
    }

    #[test]
    fn uv_derivatives_solve_the_parametrisation() {
        let p = [
            Vec3::ZERO,
            Vec3::new(2.0, 0.0, 0.0),
            Vec3::new(0.0, 3.0, 0.0),
        ];
        let uv = [
            Vec2::new(0.0, 1.0),
            Vec2::new(1.0, 1.0),
            Vec2::new(0.0, 0.0),
        ];
        let (du, dv) = uv_derivatives(p, uv).expect("regular");
        assert!(du.abs_diff_eq(Vec3::new(2.0, 0.0, 0.0), 1e-6));
        assert!(dv.abs_diff_eq(Vec3::new(0.0, -3.0, 0.0), 1e-6));
        assert!(uv_derivatives(p, [Vec2::ZERO; 3]).is_none());
    }

    #[test]
    fn ramp_gradient_is_its_slope() {
        let bump = BumpMap {
            map: ramp_map(),
            scale: 0.5,
        };
        // dB/du = 0.5 x (1/255 per texel) x 256 texels per unit u, anywhere inside.
        let slope = 0.5 * 256.0 / 255.0;
        for u in [0.2, 0.5, 0.77] {
            for filter in [TextureFilter::Bilinear, TextureFilter::Anisotropic] {
                let g = height_gradient(&bump, filter, &point(Vec2::new(u, 0.5)));
                assert!((g.x - slope).abs() < 1e-3 * slope, "{filter:?} {u}: {g}");
                assert!(g.y.abs() < 1e-6);
            }
        }
    }

    #[test]
    fn zero_bump_and_flat_normal_map_change_nothing() {
        let flat = |c: [u8; 4]| {
            TextureMap::new(Arc::new(Texture::from_rgba8(
                "flat",
                1,
                1,
                vec![c],
                TexelEncoding::Linear,
            )))
        };
        let frame = TangentFrame {
            dp_du: Vec3::X,
            dp_dv: -Vec3::Y,
            tangent: Vec4::new(1.0, 0.0, 0.0, 1.0),
        };
        let n = Vec3::new(0.2, 0.1, 1.0).normalize();
        let bump = BumpMap {
            map: ramp_map(),
            scale: 0.0,
        };
        let sets = point(Vec2::new(0.4, 0.5));
        let f = TextureFilter::default();
        assert_eq!(perturbed_normal(None, Some(&bump), f, &sets, n, &frame), n);
        let constant = BumpMap {
            map: flat([200, 0, 0, 255]),
            scale: 3.0,
        };
        assert_eq!(
            perturbed_normal(None, Some(&constant), f, &sets, n, &frame),
            n
        );
        // (0.5, 0.5, 1): codes 128 are 1/255 off 0.5 (glTF's 8-bit encoding).
        let normal = NormalMap {
            map: flat([128, 128, 255, 255]),
            scale: 1.0,
        };
        let m = perturbed_normal(Some(&normal), None, f, &sets, n, &frame);
        assert!(m.angle_between(n) < 2.0 / 255.0 * 1.5, "{m} vs {n}");
    }

    #[test]
    fn normal_map_turns_the_tangent_frame() {
        let n = Vec3::Z;
        let t = Vec4::new(1.0, 0.0, 0.0, 1.0);
        // Along +x in tangent space is along the tangent; +y along w (n x T) = +y.
        assert!(normal_mapped(n, t, Vec3::X).abs_diff_eq(Vec3::X, 1e-6));
        assert!(normal_mapped(n, t, Vec3::Y).abs_diff_eq(Vec3::Y, 1e-6));
        assert!(
            normal_mapped(n, t * Vec4::new(1., 1., 1., -1.), Vec3::Y).abs_diff_eq(-Vec3::Y, 1e-6)
        );
        // A derived tangent points the bitangent up the image (-dP/dv).
        let frame = TangentFrame {
            dp_du: Vec3::X,
            dp_dv: -Vec3::Y,
            tangent: Vec4::ZERO,
        };
        assert_eq!(frame.tangent_or_derived(n), t);
    }
}
