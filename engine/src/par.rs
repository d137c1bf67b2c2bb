//! Data-parallel loops for the per-vertex and per-triangle stages that stay on the calling
//! thread when the batch is small. Handing work to rayon wakes its sleeping workers, which
//! costs tens of microseconds a call: more than lighting or transforming a few thousand
//! vertices, and a stage of a small scene (the Cornell box has 36 triangles) makes several such
//! calls per frame. Each function gives the same result either way (pure element-wise maps), so
//! output stays the same for any thread count.
//!
//! Each takes `stage`, the number of elements of the whole stage the call is part of: a stage
//! that loops over objects (lighting the visible objects' vertices, say) decides once for all
//! of them, so many mid-sized objects still run in parallel.

use rayon::prelude::*;

/// Stages of fewer elements than this run serially.
pub const SERIAL_BELOW: usize = 4096;

/// `f(i, &mut items[i])` for every element.
pub fn for_each_mut<T, F>(stage: usize, items: &mut [T], f: F)
where
    T: Send,
    F: Fn(usize, &mut T) + Sync + Send,
{
    if stage < SERIAL_BELOW {
        items.iter_mut().enumerate().for_each(|(i, x)| f(i, x));
    } else {
        items.par_iter_mut().enumerate().for_each(|(i, x)| f(i, x));
    }
}

/// `f(&mut out[i], &input[i])` for every pair (`out` and `input` of the same length).
pub fn zip_for_each<T, U, F>(stage: usize, out: &mut [T], input: &[U], f: F)
where
    T: Send,
    U: Sync,
    F: Fn(&mut T, &U) + Sync + Send,
{
    debug_assert_eq!(out.len(), input.len());
    if stage < SERIAL_BELOW {
        out.iter_mut().zip(input).for_each(|(o, i)| f(o, i));
    } else {
        out.par_iter_mut().zip(input).for_each(|(o, i)| f(o, i));
    }
}

/// Appends `f(x)` for every `x` of `input` to `out`, in order.
pub fn extend_mapped<T, U, F>(stage: usize, out: &mut Vec<T>, input: &[U], f: F)
where
    T: Send,
    U: Sync,
    F: Fn(&U) -> T + Sync + Send,
{
    if stage < SERIAL_BELOW {
        out.extend(input.iter().map(f));
    } else {
        out.par_extend(input.par_iter().map(f));
    }
}

/// Appends `f(i)` for every `i` of `range` to `out`, in order.
pub fn extend_range<T, F>(stage: usize, out: &mut Vec<T>, range: std::ops::Range<u32>, f: F)
where
    T: Send,
    F: Fn(u32) -> T + Sync + Send,
{
    if stage < SERIAL_BELOW {
        out.extend(range.map(f));
    } else {
        out.par_extend(range.into_par_iter().map(f));
    }
}

/// Appends the elements of `input` that pass `keep` to `out`, in order.
pub fn extend_filtered<T, F>(stage: usize, out: &mut Vec<T>, input: &[T], keep: F)
where
    T: Copy + Send + Sync,
    F: Fn(&T) -> bool + Sync + Send,
{
    if stage < SERIAL_BELOW {
        out.extend(input.iter().filter(|x| keep(x)).copied());
    } else {
        out.par_extend(input.par_iter().filter(|x| keep(x)).copied());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Both sides of the threshold give the serial answer, in order.
    #[test]
    fn serial_and_parallel_paths_agree() {
        for n in [0, 1, SERIAL_BELOW - 1, SERIAL_BELOW, 3 * SERIAL_BELOW + 7] {
            // A short call in a long stage runs in parallel too.
            for stage in [n, SERIAL_BELOW] {
                let input: Vec<u32> = (0..n as u32)
                    .map(|i| i.wrapping_mul(2_654_435_761))
                    .collect();
                let expect: Vec<u64> = input.iter().map(|&x| u64::from(x) * 3).collect();

                let mut out = vec![7u64];
                extend_mapped(stage, &mut out, &input, |&x| u64::from(x) * 3);
                assert_eq!(out[0], 7, "n = {n}: existing elements are kept");
                assert_eq!(out[1..], expect[..], "extend_mapped, n = {n}");

                let mut out = Vec::new();
                extend_range(stage, &mut out, 0..n as u32, |i| {
                    u64::from(input[i as usize]) * 3
                });
                assert_eq!(out, expect, "extend_range, n = {n}");

                let mut out = Vec::new();
                extend_filtered(stage, &mut out, &input, |x| x % 3 == 0);
                let kept: Vec<u32> = input.iter().copied().filter(|x| x % 3 == 0).collect();
                assert_eq!(out, kept, "extend_filtered, n = {n}");

                let mut out = vec![0u64; n];
                zip_for_each(stage, &mut out, &input, |o, &x| *o = u64::from(x) * 3);
                assert_eq!(out, expect, "zip_for_each, n = {n}");

                let mut out = vec![0u64; n];
                for_each_mut(stage, &mut out, |i, o| *o = u64::from(input[i]) * 3);
                assert_eq!(out, expect, "for_each_mut, n = {n}");
            }
        }
    }
}
