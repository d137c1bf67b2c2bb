//! `--counter`: what a benchmark repeat measures. Wall time by default; on a noisy shared
//! machine, the instructions the render process retires, which barely move with the load:
//! counted by perf events (`perf stat -e instructions:u`) or, where perf is not permitted or
//! the machine has no counters (many VMs), by valgrind's callgrind (its `Ir` total, some 50x
//! slower to run). The count covers the whole child process: loading, rendering and writing.

use std::ffi::OsString;
use std::path::Path;
use std::process::{Command, Output};

use serde::{Deserialize, Serialize};

/// What a repeat measures.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Counter {
    /// Wall seconds of the render (the report's `seconds`).
    #[default]
    WallTime,
    /// Instructions retired by the render process (perf events, else valgrind).
    Instructions,
}

impl Counter {
    /// The `--counter` value.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::WallTime => "wall-time",
            Self::Instructions => "instructions",
        }
    }
}

/// The program that counts instructions.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InstructionTool {
    /// `perf stat -e instructions:u` (hardware counters, user space).
    Perf,
    /// `valgrind --tool=callgrind` (simulated; its `Ir` summary).
    Callgrind,
}

impl InstructionTool {
    /// The tool's name, as `bench.json` records it.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Perf => "perf",
            Self::Callgrind => "valgrind-callgrind",
        }
    }

    /// perf when it can count instructions here (probed on `true`), else valgrind when it
    /// runs; `scratch` is a folder for the probe's output.
    ///
    /// # Errors
    /// Neither works: the message says why for each.
    pub fn detect(scratch: &Path) -> Result<Self, String> {
        let perf = Self::Perf.count(Path::new("true"), &[], scratch);
        let perf_reason = match perf {
            Ok((n, out)) if out.status.success() && n > 0 => return Ok(Self::Perf),
            Ok((n, _)) => format!("it counted {n}"),
            Err(e) => e,
        };
        let valgrind = Command::new("valgrind").arg("--version").output();
        let valgrind_reason = match valgrind {
            Ok(out) if out.status.success() => return Ok(Self::Callgrind),
            Ok(out) => format!("valgrind --version exited with {}", out.status),
            Err(e) => format!("valgrind: {e}"),
        };
        Err(format!(
            "--counter instructions: perf cannot count instructions here ({perf_reason}) and \
             valgrind cannot run ({valgrind_reason}); install perf (with \
             kernel.perf_event_paranoid <= 2) or valgrind, or measure wall time"
        ))
    }

    /// Runs `program args` under the tool (output files in `scratch`) and returns the
    /// instructions it retired with the program's output.
    ///
    /// # Errors
    /// The tool cannot be started or its output holds no count.
    pub fn count(
        self,
        program: &Path,
        args: &[OsString],
        scratch: &Path,
    ) -> Result<(u64, Output), String> {
        let (mut command, counts) = match self {
            Self::Perf => {
                let counts = scratch.join("perf-stat.csv");
                let mut c = Command::new("perf");
                c.args(["stat", "-e", "instructions:u", "-x,", "-o"])
                    .arg(&counts)
                    .arg("--");
                (c, counts)
            }
            Self::Callgrind => {
                let counts = scratch.join("callgrind.out");
                let mut c = Command::new("valgrind");
                c.args(["--tool=callgrind", "-q"])
                    .arg(format!("--callgrind-out-file={}", counts.display()));
                (c, counts)
            }
        };
        let _ = std::fs::remove_file(&counts);
        let output = command
            .arg(program)
            .args(args)
            .output()
            .map_err(|e| format!("{}: {e}", self.program()))?;
        let text = std::fs::read_to_string(&counts).map_err(|e| {
            format!(
                "{} wrote no counts ({e}): {}",
                self.program(),
                last_line(&output.stderr)
            )
        })?;
        let _ = std::fs::remove_file(&counts);
        let n = match self {
            Self::Perf => parse_perf(&text),
            Self::Callgrind => parse_callgrind(&text),
        }?;
        Ok((n, output))
    }

    fn program(self) -> &'static str {
        match self {
            Self::Perf => "perf",
            Self::Callgrind => "valgrind",
        }
    }
}

/// The last non-empty line of a child's stderr (its `error:` line).
#[must_use]
pub fn last_line(stderr: &[u8]) -> String {
    String::from_utf8_lossy(stderr)
        .lines()
        .rfind(|l| !l.trim().is_empty())
        .unwrap_or("")
        .trim()
        .to_owned()
}

/// `perf stat -x,` CSV: `value,unit,event,...`; the value is `<not supported>` or `<not
/// counted>` where the machine cannot count.
fn parse_perf(text: &str) -> Result<u64, String> {
    let line = text
        .lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with('#'))
        .find(|l| {
            l.split(',')
                .nth(2)
                .is_some_and(|e| e.starts_with("instructions"))
        })
        .ok_or_else(|| "perf stat printed no instructions line".to_owned())?;
    let value = line.split(',').next().unwrap_or_default();
    value
        .parse()
        .map_err(|_| format!("perf stat -e instructions:u gave {value:?}"))
}

/// callgrind's output file: `summary: <Ir>` (the first event, instructions read).
fn parse_callgrind(text: &str) -> Result<u64, String> {
    text.lines()
        .find_map(|l| l.strip_prefix("summary:"))
        .and_then(|v| v.split_whitespace().next()?.parse().ok())
        .ok_or_else(|| "callgrind's output has no summary line".to_owned())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn perf_and_callgrind_outputs_are_read() {
        assert_eq!(
            parse_perf("# started on x\n\n1234567,,instructions:u,100.00,,\n"),
            Ok(1_234_567)
        );
        let unsupported = parse_perf("<not supported>,,instructions:u,0,100.00,,\n");
        assert!(unsupported.unwrap_err().contains("not supported"));
        assert_eq!(
            parse_callgrind("events: Ir\nsummary: 987654\ntotals: 987654\n"),
            Ok(987_654)
        );
        assert!(parse_callgrind("events: Ir\n").is_err());
    }
}
