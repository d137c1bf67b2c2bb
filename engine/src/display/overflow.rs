//! Overflow control: bringing intensities past the displayable maximum back into [0, 1].
//!
//! Foley, van Dam, Feiner & Hughes, ch. 16.1 (the illumination equation can sum past 1, and
//! display must either clamp each pixel or scale the whole image by its maximum), plus the
//! now-usual alternative, Reinhard et al. 2002, "Photographic tone reproduction for digital
//! images" (the global operator `L / (1 + L)`, here on luminance so hue is kept). Overflow
//! control belongs to display, not to lighting (DESIGN 5): [`Framebuffer::color`] stays linear
//! and unbounded (it is what EXR output writes); [`Framebuffer::display`] is its displayable
//! version, still linear, in [0, 1], ready for sRGB encoding.
//!
//! | mode | what happens to a pixel `c` |
//! |---|---|
//! | `clamp` (default) | each channel clamped to [0, 1] |
//! | `scale` | `c / m`, `m` the image's largest channel, when `m > 1` |
//! | `tonemap` | `c * 2^exposure`, then `c / (1 + L)` with `L` its Rec. 709 luminance (divided by its largest channel if that still exceeds 1) |
//!
//! Whatever the mode, a non-finite channel (NaN, +-inf) displays as 0: NaN never reaches an
//! output image.

use bevy_ecs::prelude::*;
use glam::Vec3;
use rayon::prelude::*;

use crate::scene::{Framebuffer, Overflow, OverflowMode};

/// Rec. 709 / sRGB luminance weights of linear R, G, B.
pub const LUMINANCE: Vec3 = Vec3::new(0.2126, 0.7152, 0.0722);

/// Pixels per parallel work item (each pixel is independent, so any chunking gives the same
/// result; this only sets the grain).
const CHUNK: usize = 4096;

/// Clamps each channel of `c` to [0, 1]; a non-finite channel (NaN, +-inf) becomes 0.
#[must_use]
#[inline]
pub fn clamp(c: Vec3) -> Vec3 {
    let out = Vec3::new(clamp_channel(c.x), clamp_channel(c.y), clamp_channel(c.z));
    debug_assert!(
        out.cmpge(Vec3::ZERO).all() && out.cmple(Vec3::ONE).all(),
        "clamp({c}) = {out} left [0, 1]"
    );
    out
}

/// One channel of [`clamp`]: selects, and `x * 0 == 0` for finiteness (NaN at +-inf and NaN),
/// so loops over channels vectorise.
#[must_use]
#[inline]
pub fn clamp_channel(x: f32) -> f32 {
    let c = if x < 0.0 { 0.0 } else { x };
    let c = if c > 1.0 { 1.0 } else { c };
    if x * 0.0 == 0.0 { c } else { 0.0 }
}

/// The largest finite channel of `image`, 0 for an empty or all-black image (non-finite
/// channels are ignored: they display as 0 anyway).
fn max_channel(image: &[Vec3]) -> f32 {
    let finite_max = |c: &Vec3| {
        c.to_array()
            .into_iter()
            .filter(|x| x.is_finite())
            .fold(0.0_f32, f32::max)
    };
    // max is exact and order-independent: the same for any thread count.
    image
        .par_chunks(CHUNK)
        .map(|chunk| chunk.iter().map(finite_max).fold(0.0_f32, f32::max))
        .reduce(|| 0.0, f32::max)
}

/// The factor `scale` mode multiplies the whole image by: `1 / m` with `m` the largest finite
/// channel of `image` if `m > 1`, else 1 (an image already displayable is left as it is).
#[must_use]
pub fn scale_factor(image: &[Vec3]) -> f32 {
    let max = max_channel(image);
    if max > 1.0 { 1.0 / max } else { 1.0 }
}

/// Global Reinhard tone mapping on luminance: `c * 2^exposure_stops`, then `c * L' / L` with
/// `L = 0.2126 r + 0.7152 g + 0.0722 b` and `L' = L / (1 + L)` (that is `c / (1 + L)`), so the
/// ratios between channels (the hue) are kept.
///
/// A saturated colour can still have a channel above 1 (`r / (1 + L) > 1` whenever `r > 1 + L`:
/// any colour whose largest channel exceeds its luminance does, once bright enough, e.g. a red
/// at 37). Such a colour is divided by that channel rather than clamped per channel, so its hue
/// is kept too (a per-channel clamp would shift it toward yellow or white).
///
/// `exposure_stops` is in stops (0 = as rendered, +1 = twice as bright). The result is in
/// [0, 1], below 1 unless saturated as above, monotonic in the input intensity for a fixed
/// hue, and 0 for black; a non-finite input gives 0.
#[must_use]
#[inline]
pub fn tonemap(c: Vec3, exposure_stops: f32) -> Vec3 {
    // `k c / (1 + k L)` written as `c / (1/k + L)`: `k = 2^exposure` overflows to inf from 128
    // stops on (and inf / inf made every pixel black), while `1/k` only flushes to 0 there,
    // which is the limit `c / L`; at -128 stops and below `1/k` is inf and the pixel 0, as it
    // should be.
    let inv_k = (-exposure_stops).exp2();
    // Negative channels (not radiance) count as 0 in the luminance, so 1 + L >= 1.
    let luminance = c.max(Vec3::ZERO).dot(LUMINANCE);
    let mapped = c / (inv_k + luminance);
    // NaN compares false: a non-finite colour falls through to `clamp`, which zeroes it.
    let max = mapped.max_element();
    let mapped = if max > 1.0 {
        // mapped / max, which no longer depends on the exposure.
        c / c.max_element()
    } else {
        mapped
    };
    clamp(mapped)
}

/// Overflow control of the pixels `color` into `out` (the same length) in the modes where each
/// pixel maps on its own (clamp, tonemap), as [`apply_overflow`] does; `false`, with nothing
/// written, in scale mode (it needs the whole image's maximum).
#[inline(always)] // into the rasterizer's tile pass (and its AVX2 build)
pub fn apply_pointwise(color: &[Vec3], overflow: &Overflow, out: &mut [Vec3]) -> bool {
    debug_assert_eq!(color.len(), out.len());
    match overflow.mode {
        OverflowMode::Clamp => {
            // Four pixels as twelve floats, so the channel selects run in SIMD registers.
            let mut d4 = out.chunks_exact_mut(4);
            let mut s4 = color.chunks_exact(4);
            for (d, s) in (&mut d4).zip(&mut s4) {
                let mut f = [0.0f32; 12];
                for (i, c) in s.iter().enumerate() {
                    f[3 * i..3 * i + 3].copy_from_slice(&c.to_array());
                }
                for x in &mut f {
                    *x = clamp_channel(*x);
                }
                for (i, c) in d.iter_mut().enumerate() {
                    *c = Vec3::from_slice(&f[3 * i..3 * i + 3]);
                }
            }
            for (d, &c) in d4.into_remainder().iter_mut().zip(s4.remainder()) {
                *d = clamp(c);
            }
            true
        }
        OverflowMode::Tonemap => {
            for (d, &c) in out.iter_mut().zip(color) {
                *d = tonemap(c, overflow.exposure);
            }
            true
        }
        OverflowMode::Scale => false,
    }
}

/// Overflow control of a whole image: writes the displayable version of `color` into `out`
/// (resized to `color.len()`, its allocation reused), by `overflow.mode`. Every value written
/// is in [0, 1]; the result is the same for any number of threads.
pub fn apply_overflow(color: &[Vec3], overflow: &Overflow, out: &mut Vec<Vec3>) {
    // Every element is overwritten below: only a size change needs the fill.
    if out.len() != color.len() {
        out.clear();
        out.resize(color.len(), Vec3::ZERO);
    }
    let pixels = color.par_chunks(CHUNK).zip(out.par_chunks_mut(CHUNK));
    match overflow.mode {
        OverflowMode::Clamp | OverflowMode::Tonemap => pixels.for_each(|(src, dst)| {
            apply_pointwise(src, overflow, dst);
        }),
        OverflowMode::Scale => {
            // Divide by the maximum (rather than multiply by its reciprocal) so that the
            // brightest channel maps to exactly 1.
            let max = max_channel(color);
            let divisor = if max > 1.0 { max } else { 1.0 };
            pixels.for_each(|(src, dst)| {
                for (d, &c) in dst.iter_mut().zip(src) {
                    *d = clamp(c / divisor);
                }
            });
        }
    }
}

/// Which framebuffer's display a rasterize system has already written, tile by tile with the
/// image (the display stage fused into the tile pass, so the image is not read twice), and
/// with which overflow control. [`apply_overflow_control`] skips that framebuffer once and
/// clears the mark; without a mark (or with another overflow) it does the whole pass.
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq)]
pub struct DisplayWritten {
    /// The camera whose [`Framebuffer::display`] is current.
    pub camera: Option<Entity>,
    /// The overflow control it was written with.
    pub overflow: Overflow,
}

/// Records in `written` (or, the first time, through `commands`) that `camera`'s display was
/// written with `overflow` (`camera` `None`: not written).
pub fn mark_display_written(
    written: Option<Mut<DisplayWritten>>,
    commands: &mut Commands,
    camera: Option<Entity>,
    overflow: Overflow,
) {
    let mark = DisplayWritten { camera, overflow };
    match written {
        Some(mut w) => *w = mark,
        None => commands.insert_resource(mark),
    }
}

/// Display stage: writes every [`Framebuffer::display`] from its [`Framebuffer::color`] by the
/// scene's [`Overflow`] resource ([`Overflow::default`], i.e. clamp, when there is none),
/// except the one rasterization already wrote ([`DisplayWritten`]).
pub fn apply_overflow_control(
    overflow: Option<Res<Overflow>>,
    written: Option<ResMut<DisplayWritten>>,
    mut targets: Query<(Entity, &mut Framebuffer)>,
) {
    let overflow = overflow.map(|o| *o).unwrap_or_default();
    let done = written
        .map(|mut w| std::mem::take(&mut *w))
        .filter(|w| w.overflow == overflow)
        .and_then(|w| w.camera);
    for (entity, mut framebuffer) in &mut targets {
        let framebuffer = &mut *framebuffer;
        if done == Some(entity) && framebuffer.display.len() == framebuffer.color.len() {
            continue;
        }
        apply_overflow(&framebuffer.color, &overflow, &mut framebuffer.display);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MODES: [OverflowMode; 3] = [
        OverflowMode::Clamp,
        OverflowMode::Scale,
        OverflowMode::Tonemap,
    ];

    /// Lights summing far past 1: a white-ish pixel at 37, a coloured one, and black.
    fn overexposed() -> Vec<Vec3> {
        vec![
            Vec3::splat(37.0),
            Vec3::new(37.0, 18.5, 3.7),
            Vec3::new(0.5, 0.25, 0.125),
            Vec3::ZERO,
        ]
    }

    #[test]
    fn display_skips_only_the_framebuffer_marked_written_with_this_overflow() {
        use bevy_ecs::system::RunSystemOnce;
        let mut world = World::new();
        let mut framebuffer = |value: f32| {
            let mut fb = Framebuffer::new(2, 1);
            fb.color = vec![Vec3::splat(value); 2];
            fb.display = vec![Vec3::splat(0.25); 2];
            world.spawn(fb).id()
        };
        let (marked, other) = (framebuffer(2.0), framebuffer(3.0));
        let display =
            |world: &mut World, e: Entity| world.get::<Framebuffer>(e).unwrap().display[0];
        let clamp_mode = Overflow::default();
        world.insert_resource(DisplayWritten {
            camera: Some(marked),
            overflow: clamp_mode,
        });
        world.run_system_once(apply_overflow_control).unwrap();
        assert_eq!(
            display(&mut world, marked),
            Vec3::splat(0.25),
            "left as written"
        );
        assert_eq!(display(&mut world, other), Vec3::ONE);
        // The mark is used once; a mark for another overflow is ignored.
        world.run_system_once(apply_overflow_control).unwrap();
        assert_eq!(display(&mut world, marked), Vec3::ONE);
        world.insert_resource(DisplayWritten {
            camera: Some(other),
            overflow: Overflow {
                mode: OverflowMode::Scale,
                exposure: 0.0,
            },
        });
        world.get_mut::<Framebuffer>(other).unwrap().display[0] = Vec3::ZERO;
        world.run_system_once(apply_overflow_control).unwrap();
        assert_eq!(display(&mut world, other), Vec3::ONE);
    }

    fn run(mode: OverflowMode, exposure: f32, color: &[Vec3]) -> Vec<Vec3> {
        let mut out = Vec::new();
        apply_overflow(color, &Overflow { mode, exposure }, &mut out);
        out
    }

    fn assert_displayable(out: &[Vec3]) {
        for c in out {
            assert!(c.is_finite(), "{c}");
            assert!(c.cmpge(Vec3::ZERO).all() && c.cmple(Vec3::ONE).all(), "{c}");
        }
    }

    #[test]
    fn clamp_saturates_each_channel_at_one() {
        let out = run(OverflowMode::Clamp, 0.0, &overexposed());
        assert_eq!(out[0], Vec3::ONE);
        assert_eq!(out[1], Vec3::ONE);
        assert_eq!(out[2], Vec3::new(0.5, 0.25, 0.125));
        assert_eq!(out[3], Vec3::ZERO);
        assert_eq!(clamp(Vec3::new(-0.5, 0.3, 2.0)), Vec3::new(0.0, 0.3, 1.0));
    }

    #[test]
    fn scale_maps_the_maximum_to_exactly_one_and_keeps_ratios() {
        let color = overexposed();
        let out = run(OverflowMode::Scale, 0.0, &color);
        assert_displayable(&out);
        assert_eq!(out[0], Vec3::ONE);
        assert_eq!(out[1].x, 1.0);
        let ratio = |c: Vec3| Vec3::new(c.y / c.x, c.z / c.x, 1.0);
        assert!((ratio(out[1]) - ratio(color[1])).abs().max_element() < 1e-6);
        assert!((ratio(out[2]) - ratio(color[2])).abs().max_element() < 1e-6);
        assert!((out[2] - color[2] / 37.0).abs().max_element() < 1e-7);
        assert_eq!(out[3], Vec3::ZERO);
        assert_eq!(scale_factor(&color), 1.0 / 37.0);
    }

    #[test]
    fn scale_leaves_a_displayable_image_alone() {
        let color = vec![Vec3::new(0.9, 0.2, 0.0), Vec3::new(0.1, 0.0, 0.4)];
        assert_eq!(scale_factor(&color), 1.0);
        assert_eq!(run(OverflowMode::Scale, 0.0, &color), color);
        assert_eq!(scale_factor(&[]), 1.0);
        assert_eq!(scale_factor(&[Vec3::ZERO]), 1.0);
    }

    #[test]
    fn tonemap_is_below_one_monotonic_and_keeps_hue() {
        let color = overexposed();
        let out = run(OverflowMode::Tonemap, 0.0, &color);
        assert_displayable(&out);
        // White at 37: 37 / 38.
        assert!(out[0].max_element() < 1.0, "{}", out[0]);
        assert!((out[0] - Vec3::splat(37.0 / 38.0)).abs().max_element() < 1e-6);
        assert!(out[2].max_element() < 1.0, "{}", out[2]);
        assert_eq!(out[3], Vec3::ZERO);
        // Hue: channel ratios of the input are kept, for a mild colour and for a saturated
        // one whose red would pass 1 (37 / (1 + L) > 1).
        for i in [1, 2] {
            let (c, t) = (color[i], out[i]);
            assert!((t.y / t.x - c.y / c.x).abs() < 1e-6, "{c} -> {t}");
            assert!((t.z / t.x - c.z / c.x).abs() < 1e-6, "{c} -> {t}");
        }
        assert_eq!(out[1].x, 1.0);
        // Monotonic in intensity, for grey and for colours, over many decades.
        let mut previous = [Vec3::ZERO; 3];
        for i in 1..=200 {
            let intensity = 1e-3 * 1.08_f32.powi(i);
            let grey = tonemap(Vec3::splat(intensity), 0.0);
            assert!(grey.cmpgt(previous[0]).all(), "{intensity}: {grey}");
            assert!(grey.max_element() < 1.0);
            previous[0] = grey;
            for (j, hue) in [Vec3::new(1.0, 0.6, 0.2), Vec3::new(0.1, 0.2, 1.0)]
                .into_iter()
                .enumerate()
            {
                let coloured = tonemap(hue * intensity, 0.0);
                // Non-decreasing (once saturated, constant up to rounding).
                let tolerance = Vec3::splat(1e-6);
                assert!(
                    (coloured + tolerance).cmpge(previous[j + 1]).all(),
                    "{intensity}: {coloured}"
                );
                let ratio = coloured / coloured.max_element();
                assert!((ratio - hue).abs().max_element() < 1e-5, "{coloured}");
                previous[j + 1] = coloured;
            }
        }
    }

    #[test]
    fn tonemap_exposure_is_in_stops() {
        let c = Vec3::new(0.3, 0.2, 0.1);
        let near = |a: Vec3, b: Vec3| (a - b).abs().max_element() < 1e-6;
        assert!(near(tonemap(c, 1.0), tonemap(2.0 * c, 0.0)));
        assert!(near(tonemap(c, -2.0), tonemap(0.25 * c, 0.0)));
        // Grey: L' = L / (1 + L).
        let grey = tonemap(Vec3::splat(3.0), 0.0);
        assert!((grey - Vec3::splat(0.75)).abs().max_element() < 1e-6);
    }

    #[test]
    fn tonemap_holds_at_extreme_exposures() {
        // 2^128 overflows f32: the limit there is c / L, not black (issue 15, item 5).
        let c = Vec3::new(0.3, 0.2, 0.1);
        let limit = c / c.dot(LUMINANCE);
        let limit = limit / limit.max_element().max(1.0);
        for stops in [127.0, 128.0, 200.0, f32::MAX] {
            let out = tonemap(c, stops);
            assert!((out - limit).abs().max_element() < 1e-5, "{stops}: {out}");
        }
        // A dim pixel at 128 stops is far above 1 once exposed: near the limit too.
        let dim = tonemap(c * 1e-30, 128.0);
        assert!((dim - limit).abs().max_element() < 1e-3, "{dim}");
        // Deep underexposure is black, never NaN.
        for stops in [-127.0, -128.0, -500.0, f32::MIN] {
            let out = tonemap(c, stops);
            assert!(
                out.is_finite() && out.max_element() < 1e-30,
                "{stops}: {out}"
            );
        }
        assert_eq!(tonemap(Vec3::ZERO, 200.0), Vec3::ZERO);
    }

    #[test]
    fn tonemap_keeps_a_saturated_colour_at_most_one() {
        assert_eq!(tonemap(Vec3::new(0.0, 0.0, 100.0), 0.0), Vec3::Z);
        let out = tonemap(Vec3::new(0.0, 50.0, 100.0), 0.0);
        assert_eq!(out, Vec3::new(0.0, 0.5, 1.0));
    }

    #[test]
    fn zero_stays_zero_in_every_mode() {
        for mode in MODES {
            let out = run(mode, 3.0, &[Vec3::ZERO; 5]);
            assert_eq!(out, vec![Vec3::ZERO; 5], "{mode:?}");
        }
    }

    #[test]
    fn non_finite_in_gives_zero_out_in_every_mode() {
        let color = vec![
            Vec3::new(f32::NAN, 0.5, 2.0),
            Vec3::new(f32::INFINITY, f32::NEG_INFINITY, 0.25),
            Vec3::splat(f32::NAN),
        ];
        for mode in MODES {
            let out = run(mode, 0.0, &color);
            assert_displayable(&out);
            assert_eq!(out[0].x, 0.0, "{mode:?}");
            assert_eq!(out[1].x, 0.0, "{mode:?}");
            assert_eq!(out[1].y, 0.0, "{mode:?}");
            assert_eq!(out[2], Vec3::ZERO, "{mode:?}");
        }
        // Scale ignores non-finite channels when finding the maximum.
        assert_eq!(scale_factor(&color), 0.5);
    }

    #[test]
    fn apply_overflow_reuses_the_allocation() {
        let mut out = Vec::with_capacity(64);
        out.resize(10, Vec3::ONE);
        let pointer = out.as_ptr();
        apply_overflow(&[Vec3::splat(2.0); 3], &Overflow::default(), &mut out);
        assert_eq!(out, vec![Vec3::ONE; 3]);
        assert_eq!(out.as_ptr(), pointer);
    }

    #[test]
    fn result_is_the_same_for_any_thread_count() {
        let color: Vec<Vec3> = (0..3 * CHUNK + 17)
            .map(|i| {
                let t = i as f32;
                Vec3::new(
                    (t * 0.37).sin().abs() * 40.0,
                    (t * 0.11).cos().abs(),
                    t * 1e-3,
                )
            })
            .collect();
        for mode in MODES {
            let overflow = Overflow {
                mode,
                exposure: -1.5,
            };
            let results: Vec<Vec<Vec3>> = [1, 2, 7]
                .into_iter()
                .map(|threads| {
                    let pool = rayon::ThreadPoolBuilder::new()
                        .num_threads(threads)
                        .build()
                        .unwrap();
                    let mut out = Vec::new();
                    pool.install(|| apply_overflow(&color, &overflow, &mut out));
                    out
                })
                .collect();
            assert_eq!(results[0], results[1], "{mode:?}");
            assert_eq!(results[0], results[2], "{mode:?}");
        }
    }

    #[test]
    fn system_writes_display_with_default_clamp_or_the_resource() {
        let mut world = World::new();
        let mut framebuffer = Framebuffer::new(2, 1);
        framebuffer.color = vec![Vec3::splat(37.0), Vec3::new(3.7, 0.0, 0.0)];
        let entity = world.spawn(framebuffer).id();
        let mut schedule = Schedule::default();
        schedule.add_systems(apply_overflow_control);

        schedule.run(&mut world);
        let display = &world.get::<Framebuffer>(entity).unwrap().display;
        assert_eq!(display, &vec![Vec3::ONE, Vec3::new(1.0, 0.0, 0.0)]);

        world.insert_resource(Overflow {
            mode: OverflowMode::Scale,
            exposure: 0.0,
        });
        schedule.run(&mut world);
        let display = &world.get::<Framebuffer>(entity).unwrap().display;
        assert_eq!(display[0], Vec3::ONE);
        assert!((display[1] - Vec3::new(0.1, 0.0, 0.0)).abs().max_element() < 1e-7);
    }
}
