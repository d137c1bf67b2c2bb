//! Solid textures: colour as a function of the object-space point (Peachey 1985, "Solid
//! texturing of complex surfaces"; Perlin 1985, "An image synthesizer"). The surface is carved
//! out of the solid, so there is no parametrisation to distort and no seam: the same point
//! gets the same colour in every pipeline and on both sides of every edge.
//!
//! `extras.foley.solid {kind, scale, colors}`: `checker` (cubes of side `scale`), `wood`
//! (rings around the object's y axis, `scale` apart, wobbled by noise) and `marble` (veins
//! `sin(x / scale + turbulence)`), blending `colors[0]` and `colors[1]`.

use glam::Vec3;

/// Which solid texture.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum SolidKind {
    /// Alternating cubes.
    #[default]
    Checker,
    /// Concentric rings around the y axis (Peachey's wood).
    Wood,
    /// Turbulent sine veins along x (Perlin's marble).
    Marble,
}

impl SolidKind {
    /// Parses `extras.foley.solid.kind`.
    #[must_use]
    pub fn parse(name: &str) -> Option<Self> {
        match name {
            "checker" => Some(Self::Checker),
            "wood" => Some(Self::Wood),
            "marble" => Some(Self::Marble),
            _ => None,
        }
    }
}

/// A solid texture's parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SolidTexture {
    /// The pattern.
    pub kind: SolidKind,
    /// Feature size, metres of object space (> 0).
    pub scale: f32,
    /// The two colours blended, linear RGB.
    pub colors: [Vec3; 2],
}

impl SolidTexture {
    /// The colour at object-space point `p`.
    #[must_use]
    #[inline]
    pub fn color(&self, p: Vec3) -> Vec3 {
        let q = p / self.scale;
        let t = match self.kind {
            SolidKind::Checker => {
                // A tiny shift keeps faces lying exactly on a cube boundary on one side.
                let c = (q + Vec3::splat(1e-4)).floor();
                f32::from(u8::from((c.x + c.y + c.z).rem_euclid(2.0) >= 1.0))
            }
            SolidKind::Wood => {
                let r = (q.x * q.x + q.z * q.z).sqrt() + 0.35 * noise(q * 0.7);
                let ring = r - r.floor();
                // Sharp late wood, soft early wood.
                ring * ring
            }
            SolidKind::Marble => {
                let v = (q.x * std::f32::consts::PI + 4.0 * turbulence(q)).sin();
                0.5 + 0.5 * v
            }
        };
        self.colors[0].lerp(self.colors[1], t)
    }
}

/// An integer lattice point's pseudo-random hash (a 32-bit mix; no table).
#[inline]
fn hash(x: i32, y: i32, z: i32) -> u32 {
    let mut h = (x as u32).wrapping_mul(0x8da6_b343)
        ^ (y as u32).wrapping_mul(0xd816_3841)
        ^ (z as u32).wrapping_mul(0xcb1a_b31f);
    h ^= h >> 15;
    h = h.wrapping_mul(0x2c1b_3c6d);
    h ^= h >> 12;
    h = h.wrapping_mul(0x297a_2d39);
    h ^ (h >> 15)
}

/// Gradient noise in about [-1, 1]: at each lattice point a gradient from the 12 cube-edge
/// directions, blended with the quintic fade `6t^5 - 15t^4 + 10t^3` (Perlin's construction).
#[must_use]
pub fn noise(p: Vec3) -> f32 {
    let cell = p.floor();
    let f = p - cell;
    let (ix, iy, iz) = (cell.x as i32, cell.y as i32, cell.z as i32);
    let fade = |t: f32| t * t * t * (t * (t * 6.0 - 15.0) + 10.0);
    let (u, v, w) = (fade(f.x), fade(f.y), fade(f.z));
    let grad = |dx: i32, dy: i32, dz: i32| {
        let d = f - Vec3::new(dx as f32, dy as f32, dz as f32);
        match hash(ix + dx, iy + dy, iz + dz) % 12 {
            0 => d.x + d.y,
            1 => -d.x + d.y,
            2 => d.x - d.y,
            3 => -d.x - d.y,
            4 => d.x + d.z,
            5 => -d.x + d.z,
            6 => d.x - d.z,
            7 => -d.x - d.z,
            8 => d.y + d.z,
            9 => -d.y + d.z,
            10 => d.y - d.z,
            _ => -d.y - d.z,
        }
    };
    let lerp = |a: f32, b: f32, t: f32| a + t * (b - a);
    let x00 = lerp(grad(0, 0, 0), grad(1, 0, 0), u);
    let x10 = lerp(grad(0, 1, 0), grad(1, 1, 0), u);
    let x01 = lerp(grad(0, 0, 1), grad(1, 0, 1), u);
    let x11 = lerp(grad(0, 1, 1), grad(1, 1, 1), u);
    lerp(lerp(x00, x10, v), lerp(x01, x11, v), w)
}

/// Perlin's turbulence: `sum |noise(2^i p)| / 2^i` over five octaves.
#[must_use]
pub fn turbulence(p: Vec3) -> f32 {
    let mut sum = 0.0;
    let mut scale = 1.0;
    for _ in 0..5 {
        sum += noise(p * scale).abs() / scale;
        scale *= 2.0;
    }
    sum
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_is_zero_on_the_lattice_and_bounded() {
        assert_eq!(noise(Vec3::new(3.0, -2.0, 7.0)), 0.0);
        let mut x = 0.123f32;
        for _ in 0..2000 {
            x = (x * 9301.0 + 0.4927) % 17.0;
            let v = noise(Vec3::new(x, 0.7 * x - 3.0, 1.3 * x));
            assert!(v.abs() <= 1.5, "{v}");
        }
    }

    #[test]
    fn checker_alternates_and_is_continuous_inside_a_cube() {
        let s = SolidTexture {
            kind: SolidKind::Checker,
            scale: 0.5,
            colors: [Vec3::ZERO, Vec3::ONE],
        };
        assert_eq!(s.color(Vec3::splat(0.25)), Vec3::ZERO);
        assert_eq!(s.color(Vec3::new(0.75, 0.25, 0.25)), Vec3::ONE);
        assert_eq!(s.color(Vec3::new(0.75, 0.75, 0.25)), Vec3::ZERO);
    }

    #[test]
    fn wood_and_marble_stay_between_their_colours() {
        for kind in [SolidKind::Wood, SolidKind::Marble] {
            let s = SolidTexture {
                kind,
                scale: 0.1,
                colors: [Vec3::new(0.2, 0.1, 0.0), Vec3::new(0.8, 0.6, 0.4)],
            };
            for i in 0..500 {
                let p = Vec3::new(i as f32 * 0.013, (i % 7) as f32 * 0.1, -(i as f32) * 0.007);
                let c = s.color(p);
                assert!(c.cmpge(Vec3::new(0.2, 0.1, 0.0) - 1e-5).all());
                assert!(
                    c.cmple(Vec3::new(0.8, 0.6, 0.4) + 1e-5).all(),
                    "{kind:?} {c}"
                );
            }
        }
    }
}
