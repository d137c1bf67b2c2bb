//! `--history FILE.jsonl`: one JSON line appended per run (commit, date, machine, the median
//! of every case), so a scheduled job keeps the suite's trend in one file it carries from run
//! to run (a branch, an artefact).

use std::collections::BTreeMap;
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::Path;
use std::time::{SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};

use super::BenchReport;
use super::counter::Counter;
use super::shard::Shard;

/// The machine a run measured.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Machine {
    /// CPU model (`/proc/cpuinfo`'s model name), else the architecture.
    pub cpu: String,
    /// Logical cores available to the process.
    pub cores: usize,
    /// Operating system, architecture and kernel release.
    pub os: String,
}

/// One case's medians.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct CaseMedians {
    /// Median wall seconds.
    pub median_seconds: f64,
    /// Median instructions (`--counter instructions`).
    pub median_instructions: Option<f64>,
}

/// One line of the history file.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct HistoryLine {
    /// Suite name.
    pub suite: String,
    /// The commit measured: `FOLEY_COMMIT`, else `GITHUB_SHA`, else `git rev-parse HEAD` in the
    /// working directory; `null` when none is known.
    pub commit: Option<String>,
    /// UTC time of the run, RFC 3339 (`2026-12-17T19:30:00Z`).
    pub date: String,
    /// Where it ran.
    pub machine: Machine,
    /// Worker threads of the default pool.
    pub threads: usize,
    /// What was measured.
    pub counter: Counter,
    /// The shard this run was (absent for a whole or merged suite).
    pub shard: Option<Shard>,
    /// Medians by case name.
    pub cases: BTreeMap<String, CaseMedians>,
}

/// The commit being measured, if any is known.
fn commit() -> Option<String> {
    for var in ["FOLEY_COMMIT", "GITHUB_SHA"] {
        if let Ok(v) = std::env::var(var)
            && !v.trim().is_empty()
        {
            return Some(v.trim().to_owned());
        }
    }
    let out = std::process::Command::new("git")
        .args(["rev-parse", "HEAD"])
        .stderr(std::process::Stdio::null())
        .output()
        .ok()?;
    let hash = String::from_utf8_lossy(&out.stdout).trim().to_owned();
    (out.status.success() && !hash.is_empty()).then_some(hash)
}

fn machine() -> Machine {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|text| {
            text.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_owned())
        })
        .unwrap_or_else(|| std::env::consts::ARCH.to_owned());
    let kernel = std::fs::read_to_string("/proc/sys/kernel/osrelease").unwrap_or_default();
    Machine {
        cpu,
        cores: std::thread::available_parallelism().map_or(1, usize::from),
        os: format!(
            "{} {} {}",
            std::env::consts::OS,
            std::env::consts::ARCH,
            kernel.trim()
        )
        .trim()
        .to_owned(),
    }
}

/// `seconds` since the Unix epoch as RFC 3339 UTC (days to a civil date: Hinnant's algorithm).
fn rfc3339(seconds: u64) -> String {
    let days = (seconds / 86_400) as i64;
    let rem = seconds % 86_400;
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        rem / 60 % 60,
        rem % 60
    )
}

/// The history line of `report`, measured now on this machine.
#[must_use]
pub fn history_line(report: &BenchReport) -> HistoryLine {
    let now = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    HistoryLine {
        suite: report.suite.clone(),
        commit: commit(),
        date: rfc3339(now),
        machine: machine(),
        threads: report.threads,
        counter: report.counter,
        shard: report.shard,
        cases: report
            .cases
            .iter()
            .map(|c| {
                (
                    c.name.clone(),
                    CaseMedians {
                        median_seconds: c.median_seconds,
                        median_instructions: c.instructions.as_ref().map(|i| i.median),
                    },
                )
            })
            .collect(),
    }
}

/// Appends `line` to `path` as one JSON line (created if missing; a last line without its
/// newline gets one first).
///
/// # Errors
/// The file cannot be opened or written (the message names it).
pub fn append(path: &Path, line: &HistoryLine) -> Result<(), String> {
    let fail = |e: std::io::Error| format!("{}: cannot append: {e}", path.display());
    let mut file = std::fs::OpenOptions::new()
        .create(true)
        .read(true)
        .append(true)
        .open(path)
        .map_err(fail)?;
    let mut text = serde_json::to_string(line).expect("a history line serialises");
    text.push('\n');
    if file.seek(SeekFrom::End(0)).map_err(fail)? > 0 {
        let mut last = [0u8];
        file.seek(SeekFrom::End(-1)).map_err(fail)?;
        file.read_exact(&mut last).map_err(fail)?;
        if last[0] != b'\n' {
            text.insert(0, '\n');
        }
    }
    file.write_all(text.as_bytes()).map_err(fail)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dates_are_rfc3339_utc() {
        assert_eq!(rfc3339(0), "1970-01-01T00:00:00Z");
        // 2000-02-29 (a leap day of a century year) 12:34:56.
        assert_eq!(rfc3339(951_827_696), "2000-02-29T12:34:56Z");
        assert_eq!(rfc3339(1_798_761_599), "2026-12-31T23:59:59Z");
    }
}
