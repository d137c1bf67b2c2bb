//! A `foley` binary run as a child process, one `foley render` per repeat: how an earlier
//! binary is measured (`--baseline-bin`), and this one beside it, so both pay the same
//! process and file costs; also how instructions are counted (a whole process is what perf
//! and valgrind count). Only the render CLI of DESIGN 7 is used, which earlier binaries have.

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::Command;

use super::counter::{InstructionTool, last_line};
use super::sample::Sample;
use crate::render::RenderOptions;

/// A binary to run renders with.
#[derive(Clone, Debug)]
pub struct ChildRenderer {
    /// The `foley` executable.
    pub program: PathBuf,
    /// Counts instructions with this tool (else wall time only).
    pub counter: Option<InstructionTool>,
    /// A folder for the child's image and report.
    pub scratch: PathBuf,
}

impl ChildRenderer {
    /// The `foley render` arguments for `opts` (image and report in the scratch folder).
    fn args(&self, opts: &RenderOptions) -> Vec<OsString> {
        let mut args: Vec<OsString> = vec!["render".into(), opts.scene.clone().into()];
        let mut flag = |name: &str, value: OsString| {
            args.push(name.into());
            args.push(value);
        };
        flag("--pipeline", opts.pipeline.name().into());
        flag("-o", self.scratch.join("image.png").into());
        flag("--report", self.scratch.join("report.json").into());
        flag("--spp", opts.spp.to_string().into());
        flag("--seed", opts.seed.to_string().into());
        if let Some(w) = opts.width {
            flag("--width", w.to_string().into());
        }
        if let Some(h) = opts.height {
            flag("--height", h.to_string().into());
        }
        if let Some(t) = opts.threads {
            flag("--threads", t.to_string().into());
        }
        if let Some(r) = &opts.reference {
            flag("--reference", r.clone().into());
        }
        for (k, v) in &opts.settings {
            flag("--set", format!("{k}={v}").into());
        }
        args
    }

    /// Renders `opts` once and reads the child's report.
    ///
    /// # Errors
    /// The child cannot start, fails (its `error:` line is quoted) or writes no report.
    pub fn render(&self, opts: &RenderOptions) -> Result<Sample, String> {
        let args = self.args(opts);
        let report_path = self.scratch.join("report.json");
        let _ = std::fs::remove_file(&report_path);
        let (instructions, output) = match self.counter {
            Some(tool) => {
                let (n, out) = tool.count(&self.program, &args, &self.scratch)?;
                (Some(n), out)
            }
            None => (
                None,
                Command::new(&self.program)
                    .args(&args)
                    .output()
                    .map_err(|e| format!("{}: {e}", self.program.display()))?,
            ),
        };
        if !output.status.success() {
            return Err(format!(
                "{} exited with {}: {}",
                self.program.display(),
                output.status,
                last_line(&output.stderr)
            ));
        }
        let text = std::fs::read_to_string(&report_path)
            .map_err(|e| format!("{} wrote no report: {e}", self.program.display()))?;
        let report = serde_json::from_str(&text)
            .map_err(|e| format!("{}: its report is not JSON: {e}", self.program.display()))?;
        let mut sample =
            Sample::from_report(&report).map_err(|e| format!("{}: {e}", self.program.display()))?;
        sample.instructions = instructions;
        Ok(sample)
    }
}

/// A scratch folder inside `out` for children's files, removed when dropped.
#[derive(Debug)]
pub struct Scratch(pub PathBuf);

impl Scratch {
    /// Creates `out/.scratch-<pid>`.
    ///
    /// # Errors
    /// The folder cannot be created.
    pub fn new(out: &Path) -> Result<Self, String> {
        let path = out.join(format!(".scratch-{}", std::process::id()));
        std::fs::create_dir_all(&path)
            .map_err(|e| format!("{}: cannot create: {e}", path.display()))?;
        Ok(Self(path))
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}
