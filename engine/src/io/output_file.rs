//! Output files written safely (issue 15, item 6): checked before any work is spent, written
//! through a temporary file and renamed over the target only once complete, so a failed write
//! never leaves a truncated file where the previous good one was.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Creates a temporary file beside `path`, runs `write` on it, flushes and syncs it, then
/// renames it to `path` (atomic on one file system). On any error the temporary file is
/// removed and `path` is left as it was. The message says what failed.
pub fn write_atomically(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<File>) -> Result<(), String>,
) -> Result<(), String> {
    let name = path
        .file_name()
        .ok_or_else(|| "not a file name".to_owned())?
        .to_string_lossy();
    let temporary = folder_of(path).join(format!(".{name}.{}.tmp", std::process::id()));
    let result = (|| {
        let file = File::create(&temporary)
            .map_err(|e| format!("cannot create {}: {e}", shown(&temporary)))?;
        let mut writer = BufWriter::new(file);
        write(&mut writer)?;
        writer.flush().map_err(|e| e.to_string())?;
        writer
            .get_ref()
            .sync_all()
            .map_err(|e| format!("cannot sync: {e}"))?;
        std::fs::rename(&temporary, path).map_err(|e| format!("cannot rename into place: {e}"))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&temporary);
    }
    result
}

/// The folder `path` lives in (`.` for a bare file name).
fn folder_of(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

fn shown(path: &Path) -> String {
    super::file_access::shown(&path.to_string_lossy())
}

/// The file `path` names, with its folder canonicalised (the file itself may not exist yet),
/// so two spellings of one file compare equal.
fn identity(path: &Path) -> Option<PathBuf> {
    if let Ok(p) = path.canonicalize() {
        return Some(p);
    }
    Some(folder_of(path).canonicalize().ok()?.join(path.file_name()?))
}

/// Checks, before rendering, that every output (`(flag, path)`) can be written: its folder
/// exists, it is not a folder, and it is neither another output nor one of the `inputs` (the
/// scene file, the reference), which it would overwrite. The message names the flag and path.
pub fn check_outputs(outputs: &[(&str, &Path)], inputs: &[(&str, &Path)]) -> Result<(), String> {
    for (i, &(flag, path)) in outputs.iter().enumerate() {
        let folder = folder_of(path);
        if !folder.is_dir() {
            return Err(format!(
                "{flag} {}: the folder {} does not exist",
                shown(path),
                shown(folder)
            ));
        }
        if path.is_dir() {
            return Err(format!("{flag} {}: is a folder, not a file", shown(path)));
        }
        let Some(id) = identity(path) else { continue };
        let others = outputs[..i].iter().chain(inputs);
        for &(other_flag, other) in others {
            if identity(other).is_some_and(|o| o == id) {
                return Err(format!(
                    "{flag} {}: is the same file as {other_flag} {} (it would be overwritten)",
                    shown(path),
                    shown(other)
                ));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(case: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("foley_output_file_{case}_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn a_failed_write_keeps_the_previous_file() {
        let dir = scratch("failed");
        let path = dir.join("image.png");
        std::fs::write(&path, b"previous good image").unwrap();
        let e = write_atomically(&path, |w| {
            w.write_all(b"half of a new ima")
                .map_err(|e| e.to_string())?;
            Err("encoder failed".to_owned())
        })
        .unwrap_err();
        assert_eq!(e, "encoder failed");
        assert_eq!(std::fs::read(&path).unwrap(), b"previous good image");
        let left: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
        assert_eq!(left.len(), 1, "the temporary file is removed");
        write_atomically(&path, |w| w.write_all(b"new").map_err(|e| e.to_string())).unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"new");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn outputs_are_checked_against_folders_inputs_and_each_other() {
        let dir = scratch("check");
        let scene = dir.join("scene.gltf");
        std::fs::write(&scene, b"{}").unwrap();
        let image = dir.join("out.png");
        let missing = dir.join("no/such/folder/out.png");
        assert!(check_outputs(&[("-o", &image)], &[("scene", &scene)]).is_ok());
        let e = check_outputs(&[("-o", &missing)], &[]).unwrap_err();
        assert!(e.contains("does not exist"), "{e}");
        let e = check_outputs(
            &[("-o", &image), ("--report", &scene)],
            &[("scene", &scene)],
        )
        .unwrap_err();
        assert!(
            e.contains("--report") && e.contains("same file as scene"),
            "{e}"
        );
        // Another spelling of the same file.
        let dotted = dir.join(".").join("out.png");
        let e = check_outputs(&[("-o", &image), ("--report", &dotted)], &[]).unwrap_err();
        assert!(e.contains("same file as -o"), "{e}");
        let e = check_outputs(&[("-o", &dir)], &[]).unwrap_err();
        assert!(e.contains("is a folder"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
