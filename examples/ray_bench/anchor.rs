//! `ray_bench --anchor DIR`: the BVH on the triangles and rays `benches/anchors/
//! embree_side_by_side.py` hands Embree (`DIR/V.bin`, `DIR/F.bin`, `DIR/SET_o.bin`,
//! `DIR/SET_d.bin`: little-endian f32 / u32 triples), traced the way its C harness traces them
//! (blocks of 4096 rays shared out between the threads, rays from t = 0, unbounded), printing
//! the same JSON lines: the build, then per ray set, query and thread count the seconds of each
//! repetition, the hits and the sum of the hit triangles' indices (Embree's primID checksum).

use std::path::{Path, PathBuf};
use std::time::Instant;

use foley_engine::accel::{PACKET, Ray, SceneBvh, TraversalCounts};
use foley_engine::batch::WorldBatch;
use glam::Vec3;
use rayon::prelude::*;

/// What `--anchor` reads off the command line.
pub struct AnchorArgs {
    pub dir: PathBuf,
    pub reps: usize,
    pub threads: Vec<usize>,
    pub modes: Vec<String>,
    pub sets: Vec<String>,
    /// Trace only the first `limit` rays of each set (0: all).
    pub limit: usize,
    /// Skip the per-ray node and triangle counts (for instruction counting).
    pub stats: bool,
}

/// Rays a worker takes at a time, as the C harness.
const BLOCK: usize = 4096;
const MISS: u32 = u32::MAX;

fn read_triples<T: Copy>(path: &Path, from: fn([u8; 4]) -> T) -> Result<Vec<[T; 3]>, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    if bytes.len() % 12 != 0 {
        return Err(format!(
            "{}: {} bytes is not a whole number of triples",
            path.display(),
            bytes.len()
        ));
    }
    Ok(bytes
        .chunks_exact(12)
        .map(|c| {
            let v = |i: usize| from([c[i], c[i + 1], c[i + 2], c[i + 3]]);
            [v(0), v(4), v(8)]
        })
        .collect())
}

/// The query a mode names, over one block of rays, writing each ray's hit triangle (or
/// [`MISS`]; any-hit queries write 1 for blocked). Not inlined, so callgrind can count
/// exactly the tracing (`--toggle-collect=*anchor_trace*`).
#[inline(never)]
fn anchor_trace(bvh: &SceneBvh, mode: &str, rays: &[Ray], out: &mut [u32]) {
    match mode {
        "single" => {
            for (r, o) in rays.iter().zip(out) {
                *o = bvh.closest_hit(r, None).map_or(MISS, |h| h.triangle);
            }
        }
        "occ1" => {
            for (r, o) in rays.iter().zip(out) {
                *o = if bvh.occluded(r, None) { 1 } else { MISS };
            }
        }
        "p8" => {
            let mut hits = [None; PACKET];
            for (r, o) in rays.chunks(PACKET).zip(out.chunks_mut(PACKET)) {
                let hits = &mut hits[..r.len()];
                bvh.closest_hit_packet(r, None, hits);
                for (h, o) in hits.iter().zip(o) {
                    *o = h.map_or(MISS, |h| h.triangle);
                }
            }
        }
        "occ8" => {
            let (mut blocked, skips) = ([false; PACKET], [None; PACKET]);
            for (r, o) in rays.chunks(PACKET).zip(out.chunks_mut(PACKET)) {
                let blocked = &mut blocked[..r.len()];
                bvh.occluded_packet(r, &skips[..r.len()], blocked);
                for (b, o) in blocked.iter().zip(o) {
                    *o = if *b { 1 } else { MISS };
                }
            }
        }
        _ => unreachable!("modes are checked before tracing"),
    }
}

/// Runs the side-by-side measurement (see the module doc).
///
/// # Errors
/// A missing or malformed file, an unknown mode or a bad thread count.
pub fn run(a: &AnchorArgs) -> Result<(), String> {
    for m in &a.modes {
        if !["single", "p8", "occ1", "occ8"].contains(&m.as_str()) {
            return Err(format!(
                "--modes: unknown mode {m:?} (single, p8, occ1, occ8)"
            ));
        }
    }
    let positions = read_triples(&a.dir.join("V.bin"), f32::from_le_bytes)?;
    let triangles = read_triples(&a.dir.join("F.bin"), u32::from_le_bytes)?;
    if let Some(bad) = triangles
        .iter()
        .flatten()
        .find(|&&i| i as usize >= positions.len())
    {
        return Err(format!(
            "{}: vertex index {bad} past the {} vertices",
            a.dir.join("F.bin").display(),
            positions.len()
        ));
    }
    let batch = WorldBatch {
        positions: positions.into_iter().map(Vec3::from).collect(),
        triangles,
        ..WorldBatch::default()
    };
    let start = Instant::now();
    let bvh = SceneBvh::build(&batch);
    let build_ms = start.elapsed().as_secs_f64() * 1e3;
    let phases: Vec<String> = bvh
        .build_phases
        .named()
        .iter()
        .map(|(name, ms)| format!("\"{name}\": {ms:.2}"))
        .collect();
    println!(
        "{{\"build_ms\": {build_ms:.2}, \"phases_ms\": {{{}}}, \"triangles\": {}, \"nodes\": {}, \"depth\": {}, \"sah_cost\": {:.3}}}",
        phases.join(", "),
        bvh.len(),
        bvh.nodes(),
        bvh.depth(),
        bvh.sah_cost()
    );
    for set in &a.sets {
        let o = read_triples(&a.dir.join(format!("{set}_o.bin")), f32::from_le_bytes)?;
        let d = read_triples(&a.dir.join(format!("{set}_d.bin")), f32::from_le_bytes)?;
        let n = if a.limit > 0 {
            o.len().min(a.limit)
        } else {
            o.len()
        };
        let rays: Vec<Ray> = o[..n]
            .iter()
            .zip(&d[..n])
            .enumerate()
            .map(|(i, (o, d))| {
                Ray::new(Vec3::from(*o), Vec3::from(*d), 0.0, f32::INFINITY)
                    .map_err(|e| format!("{set} ray {i}: {e}"))
            })
            .collect::<Result<_, _>>()?;
        let mut out = vec![MISS; n];
        for mode in &a.modes {
            for &threads in &a.threads {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .map_err(|e| format!("--threads {threads}: {e}"))?;
                let warm = n.min(65536);
                anchor_trace(&bvh, mode, &rays[..warm], &mut out[..warm]);
                let times: Vec<f64> = (0..a.reps)
                    .map(|_| {
                        let t = Instant::now();
                        pool.install(|| {
                            rays.par_chunks(BLOCK)
                                .zip(out.par_chunks_mut(BLOCK))
                                .for_each(|(r, o)| anchor_trace(&bvh, mode, r, o));
                        });
                        t.elapsed().as_secs_f64()
                    })
                    .collect();
                let hits = out.iter().filter(|&&h| h != MISS).count();
                let checksum: u64 = out
                    .iter()
                    .filter(|&&h| h != MISS)
                    .map(|&h| u64::from(h))
                    .sum();
                let times: Vec<String> = times.iter().map(|t| format!("{t:.6}")).collect();
                let mut line = format!(
                    "{{\"rays\": \"{set}\", \"mode\": \"{mode}\", \"threads\": {threads}, \"nrays\": {n}, \"times\": [{}], \"hits\": {hits}, \"primid_checksum\": {checksum}",
                    times.join(", ")
                );
                if a.stats && mode == "single" && threads == a.threads[0] {
                    let c = rays
                        .par_iter()
                        .map(|r| {
                            let mut c = TraversalCounts::default();
                            let _ = bvh.closest_hit_counted(r, None, &mut c);
                            c
                        })
                        .reduce(TraversalCounts::default, |a, b| TraversalCounts {
                            nodes: a.nodes + b.nodes,
                            triangles: a.triangles + b.triangles,
                        });
                    line += &format!(
                        ", \"nodes_per_ray\": {:.3}, \"triangles_per_ray\": {:.3}",
                        c.nodes as f64 / n as f64,
                        c.triangles as f64 / n as f64
                    );
                }
                println!("{line}}}");
            }
        }
    }
    Ok(())
}
