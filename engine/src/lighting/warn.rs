//! Warn's lighting controls (Warn 1983; FvDFH 16.1.5): `cos^p(gamma)` about the beam, a cone of
//! half-angle delta, and flaps (slabs in the light's frame).

use glam::Vec3;

use crate::scene::Flaps;

/// The directional factor of a Warn light at point `p_light` in the light's own frame
/// (+z along the beam, metres): `cos^p(gamma)` inside the cone and flaps, 0 outside.
///
/// `cos_cone` is `cos(delta)` or `None`; `smooth` is glTF's spot falloff `(cos inner, cos
/// outer)`. `p = 0` is uniform in every direction (a point light shaped only by cone and flaps).
/// `one_sided` lights (area samples) send nothing behind their z = 0 plane.
#[must_use]
#[inline]
pub fn warn_factor(
    p_light: Vec3,
    p: f32,
    cos_cone: Option<f32>,
    smooth: Option<(f32, f32)>,
    flaps: &Flaps,
    one_sided: bool,
) -> f32 {
    if !inside(flaps.x, p_light.x) || !inside(flaps.y, p_light.y) || !inside(flaps.z, p_light.z) {
        return 0.0;
    }
    let d = p_light.length();
    if d == 0.0 {
        return if one_sided { 0.0 } else { 1.0 };
    }
    let cos_gamma = p_light.z / d;
    if one_sided && cos_gamma <= 0.0 {
        return 0.0;
    }
    if let Some(cos_delta) = cos_cone
        && cos_gamma < cos_delta
    {
        return 0.0;
    }
    let mut factor = if p == 0.0 {
        1.0
    } else if cos_gamma <= 0.0 {
        0.0
    } else {
        cos_gamma.min(1.0).powf(p)
    };
    if let Some((cos_inner, cos_outer)) = smooth {
        // glTF KHR_lights_punctual's recommended falloff: squared linear ramp in cos.
        let t = if cos_inner > cos_outer {
            ((cos_gamma - cos_outer) / (cos_inner - cos_outer)).clamp(0.0, 1.0)
        } else if cos_gamma >= cos_outer {
            1.0
        } else {
            0.0
        };
        factor *= t * t;
    }
    factor
}

#[inline]
fn inside(slab: Option<[f32; 2]>, x: f32) -> bool {
    slab.is_none_or(|[lo, hi]| x >= lo && x <= hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    const NO_FLAPS: Flaps = Flaps {
        x: None,
        y: None,
        z: None,
    };

    #[test]
    fn cos_power_concentration() {
        let gamma = 0.5f32;
        let q = Vec3::new(gamma.sin(), 0.0, gamma.cos()) * 3.0;
        for p in [1.0, 4.0, 32.0] {
            let f = warn_factor(q, p, None, None, &NO_FLAPS, false);
            assert!((f - gamma.cos().powf(p)).abs() < 1e-6, "p = {p}");
        }
        assert_eq!(warn_factor(-q, 4.0, None, None, &NO_FLAPS, false), 0.0);
        assert_eq!(warn_factor(-q, 0.0, None, None, &NO_FLAPS, false), 1.0);
    }

    #[test]
    fn cone_cuts_at_delta() {
        let delta = 0.3f32;
        let inside_cone = Vec3::new((delta - 1e-3).sin(), 0.0, (delta - 1e-3).cos());
        let outside_cone = Vec3::new((delta + 1e-3).sin(), 0.0, (delta + 1e-3).cos());
        assert!(warn_factor(inside_cone, 1.0, Some(delta.cos()), None, &NO_FLAPS, false) > 0.9);
        assert_eq!(
            warn_factor(outside_cone, 1.0, Some(delta.cos()), None, &NO_FLAPS, false),
            0.0
        );
    }

    #[test]
    fn flaps_are_slabs_in_light_frame() {
        let flaps = Flaps {
            x: Some([-0.5, 0.5]),
            y: Some([-0.2, 0.3]),
            z: Some([1.0, 10.0]),
        };
        assert!(warn_factor(Vec3::new(0.4, 0.25, 2.0), 0.0, None, None, &flaps, false) == 1.0);
        assert_eq!(
            warn_factor(Vec3::new(0.6, 0.0, 2.0), 0.0, None, None, &flaps, false),
            0.0
        );
        assert_eq!(
            warn_factor(Vec3::new(0.0, -0.25, 2.0), 0.0, None, None, &flaps, false),
            0.0
        );
        assert_eq!(
            warn_factor(Vec3::new(0.0, 0.0, 0.5), 0.0, None, None, &flaps, false),
            0.0
        );
    }

    #[test]
    fn one_sided_and_smooth_falloff() {
        assert_eq!(
            warn_factor(Vec3::new(1.0, 0.0, -0.1), 0.0, None, None, &NO_FLAPS, true),
            0.0
        );
        let (inner, outer) = (0.2f32, 0.4f32);
        let smooth = Some((inner.cos(), outer.cos()));
        let at = |g: f32| {
            warn_factor(
                Vec3::new(g.sin(), 0.0, g.cos()),
                0.0,
                None,
                smooth,
                &NO_FLAPS,
                false,
            )
        };
        assert_eq!(at(0.1), 1.0);
        assert_eq!(at(0.5), 0.0);
        let mid = at(0.3);
        let t = (0.3f32.cos() - outer.cos()) / (inner.cos() - outer.cos());
        assert!((mid - t * t).abs() < 1e-5);
    }
}
