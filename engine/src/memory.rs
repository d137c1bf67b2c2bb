//! The memory a render may use (issue 15, item 4): estimated before anything large is
//! allocated and refused over a limit with one clear error, instead of an abort and a
//! backtrace when the allocator gives up.
//!
//! The limit defaults to half of the memory available to this process: the lower of the
//! system's `MemAvailable` and what the cgroup (v2 `memory.max` minus `memory.current`, or v1
//! `memory.limit_in_bytes`) still allows.

use bevy_ecs::prelude::*;

use crate::scene::{Camera, Mesh};

/// Bytes a render keeps per drawn triangle, over every pipeline: the world batch (positions,
/// normals, indices, material ids), the view batch with its largest payload and clipped
/// copies, and the ray tracer's BVH; rounded up.
pub const BYTES_PER_TRIANGLE: f64 = 512.0;

/// Bytes a render keeps per pixel: linear colour, display, depth, coverage and accumulation.
pub const BYTES_PER_PIXEL: f64 = 64.0;

/// The most bytes a render may allocate for its large buffers.
#[derive(Resource, Clone, Copy, Debug, PartialEq, Eq)]
pub struct MemoryLimit {
    /// Bytes.
    pub bytes: u64,
}

/// Used when nothing can be read off the system (not Linux, no /proc).
const FALLBACK_AVAILABLE: u64 = 8 << 30;

impl Default for MemoryLimit {
    fn default() -> Self {
        Self::detect()
    }
}

impl MemoryLimit {
    /// Half of the memory available to this process (see the module docs).
    #[must_use]
    pub fn detect() -> Self {
        let system = read_meminfo_available();
        let cgroup = read_cgroup_headroom();
        let available = match (system, cgroup) {
            (Some(s), Some(c)) => s.min(c),
            (Some(a), None) | (None, Some(a)) => a,
            (None, None) => FALLBACK_AVAILABLE,
        };
        Self {
            bytes: available / 2,
        }
    }

    /// Checks that `bytes` (an estimate, in f64 so an absurd scene cannot overflow it) fits;
    /// the message says what needs it and by how much it is over.
    pub fn check(&self, what: &str, bytes: f64) -> Result<(), String> {
        if bytes.is_finite() && bytes <= self.bytes as f64 {
            Ok(())
        } else {
            Err(format!(
                "{what} needs about {} but the memory limit is {} (--max-memory; default half \
                 of the available memory)",
                human(bytes),
                human(self.bytes as f64)
            ))
        }
    }
}

/// What decides the size of a render's large buffers.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderSize {
    /// Triangles over every mesh instance (an instanced mesh counts once per instance: that is
    /// how a small file amplifies).
    pub triangles: f64,
    /// Pixels of the largest camera.
    pub pixels: f64,
}

impl RenderSize {
    /// Of `world` as it stands (cameras already sized). In f64: an absurd scene cannot
    /// overflow it.
    pub fn of(world: &mut World) -> Self {
        let triangles = world
            .query::<&Mesh>()
            .iter(world)
            .map(|m| m.0.triangle_count() as f64)
            .sum();
        let pixels = world
            .query::<&Camera>()
            .iter(world)
            .map(|c| f64::from(c.width) * f64::from(c.height))
            .fold(0.0, f64::max);
        Self { triangles, pixels }
    }

    /// The estimated bytes ([`BYTES_PER_TRIANGLE`], [`BYTES_PER_PIXEL`]).
    #[must_use]
    pub fn bytes(&self) -> f64 {
        self.triangles * BYTES_PER_TRIANGLE + self.pixels * BYTES_PER_PIXEL
    }

    /// What needs the memory, for [`MemoryLimit::check`].
    #[must_use]
    pub fn describe(&self) -> String {
        format!(
            "the render ({:.0} triangles over every instance, {:.0} pixels)",
            self.triangles, self.pixels
        )
    }
}

/// `1.5 GiB`, `12.0 MiB`, `inf`.
#[must_use]
pub fn human(bytes: f64) -> String {
    if !bytes.is_finite() {
        return "an unbounded amount".to_owned();
    }
    let units = ["B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"];
    let mut value = bytes;
    let mut unit = 0;
    while value >= 1024.0 && unit + 1 < units.len() {
        value /= 1024.0;
        unit += 1;
    }
    if unit == 0 {
        format!("{value:.0} B")
    } else if value >= 1024.0 {
        format!("{value:.1e} {}", units[unit])
    } else {
        format!("{value:.1} {}", units[unit])
    }
}

/// Parses `4G`, `512M`, `1.5GiB`, `1000000` (bytes) into bytes.
pub fn parse_bytes(text: &str) -> Result<u64, String> {
    let t = text.trim();
    let split = t
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(t.len());
    let (number, unit) = t.split_at(split);
    let value: f64 = number
        .parse()
        .map_err(|_| format!("{text:?}: expected a size such as 4G, 512M or 1000000"))?;
    let scale: f64 = match unit.trim().to_ascii_lowercase().as_str() {
        "" | "b" => 1.0,
        "k" | "kb" | "kib" => 1024.0,
        "m" | "mb" | "mib" => 1024.0 * 1024.0,
        "g" | "gb" | "gib" => 1024.0 * 1024.0 * 1024.0,
        "t" | "tb" | "tib" => 1024.0 * 1024.0 * 1024.0 * 1024.0,
        other => {
            return Err(format!(
                "{text:?}: unknown unit {other:?} (use K, M, G or T)"
            ));
        }
    };
    let bytes = value * scale;
    if bytes.is_finite() && bytes >= 1.0 && bytes < u64::MAX as f64 {
        Ok(bytes as u64)
    } else {
        Err(format!("{text:?}: must be at least 1 byte"))
    }
}

fn read_meminfo_available() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    kib.checked_mul(1024)
}

fn read_number(path: &str) -> Option<u64> {
    std::fs::read_to_string(path).ok()?.trim().parse().ok()
}

/// What this process's cgroup still allows, if it sets a limit.
fn read_cgroup_headroom() -> Option<u64> {
    // cgroup v2: the process's own group, from /proc/self/cgroup ("0::/path").
    let own = std::fs::read_to_string("/proc/self/cgroup")
        .ok()
        .and_then(|t| {
            t.lines()
                .find_map(|l| l.strip_prefix("0::").map(str::to_owned))
        });
    let mut folders = Vec::new();
    if let Some(own) = own {
        folders.push(format!("/sys/fs/cgroup{}", own.trim_end_matches('/')));
    }
    folders.push("/sys/fs/cgroup".to_owned());
    for folder in folders {
        if let Some(max) = read_number(&format!("{folder}/memory.max")) {
            let current = read_number(&format!("{folder}/memory.current")).unwrap_or(0);
            return Some(max.saturating_sub(current));
        }
    }
    // cgroup v1 (an unlimited group reports a huge number: keep it, `min` ignores it).
    let limit = read_number("/sys/fs/cgroup/memory/memory.limit_in_bytes")?;
    let usage = read_number("/sys/fs/cgroup/memory/memory.usage_in_bytes").unwrap_or(0);
    Some(limit.saturating_sub(usage))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_with_units() {
        assert_eq!(parse_bytes("1000000"), Ok(1_000_000));
        assert_eq!(parse_bytes("4G"), Ok(4 << 30));
        assert_eq!(parse_bytes("512 MiB"), Ok(512 << 20));
        assert_eq!(parse_bytes("1.5k"), Ok(1536));
        assert!(parse_bytes("lots").is_err());
        assert!(parse_bytes("0").is_err());
        assert!(parse_bytes("4Q").unwrap_err().contains("unknown unit"));
        assert!(parse_bytes("1e300").is_err());
    }

    #[test]
    fn limits_refuse_over_and_non_finite() {
        let limit = MemoryLimit { bytes: 1 << 30 };
        assert!(limit.check("the framebuffer", 1e9).is_ok());
        let e = limit.check("the framebuffer", 2e9).unwrap_err();
        assert!(
            e.contains("the framebuffer needs about 1.9 GiB") && e.contains("1.0 GiB"),
            "{e}"
        );
        assert!(limit.check("x", f64::INFINITY).is_err());
        assert!(limit.check("x", f64::NAN).is_err());
    }

    #[test]
    fn the_detected_limit_is_positive_and_below_the_machine() {
        let limit = MemoryLimit::detect();
        assert!(limit.bytes > 0);
        if let Some(available) = read_meminfo_available() {
            assert!(limit.bytes <= available / 2 + 1);
        }
    }
}
