//! The files a scene refers to (buffers, images), read through one confined, size-bounded
//! reader (issue 15, item 1).
//!
//! A scene file is untrusted input: its URIs must not reach beyond the scene's own folder. A
//! relative URI is percent-decoded, joined to the folder and canonicalised (resolving `..` and
//! symlinks), and must still lie inside the canonical folder; absolute paths, `file:` URIs and
//! other schemes are refused unless the caller allows paths outside ([`FileAccess::allow_outside`],
//! the CLI's `--allow-outside-paths`). Only regular files are opened (never a device, a FIFO or
//! a folder), at most the bytes the caller expects are read, and no byte of a file ever appears
//! in a message: errors name the scene file, the element and the (escaped) URI.

use std::io::Read;
use std::path::{Path, PathBuf};

use crate::error::SceneError;

/// Where a scene's external files may be read from.
#[derive(Clone, Debug, Default)]
pub struct FileAccess {
    /// The scene's folder; `None` when the scene came from bytes (only `data:` URIs then).
    root: Option<PathBuf>,
    /// Absolute paths, `file:` URIs and relative paths leaving `root` are allowed.
    outside: bool,
}

/// A URI resolved to its bytes' origin, before anything is read.
#[derive(Debug, PartialEq, Eq)]
pub enum UriTarget<'u> {
    /// `data:[<mediatype>];base64,<payload>`: the payload (still encoded) and its media type.
    Data {
        /// The media type before `;base64`, e.g. `image/png` (may be empty).
        media_type: &'u str,
        /// The base64 text.
        payload: &'u str,
    },
    /// A file on disk, already checked against the confinement.
    File(PathBuf),
}

impl FileAccess {
    /// Files relative to `folder` (the scene file's folder), confined to it.
    #[must_use]
    pub fn confined_to(folder: &Path) -> Self {
        Self {
            root: Some(folder.to_owned()),
            outside: false,
        }
    }

    /// No external files at all (a scene given as bytes): only `data:` URIs resolve.
    #[must_use]
    pub fn embedded_only() -> Self {
        Self::default()
    }

    /// Allows (or not) absolute paths, `file:` URIs and relative paths that leave the folder.
    #[must_use]
    pub fn allow_outside(mut self, allow: bool) -> Self {
        self.outside = allow;
        self
    }

    /// Whether paths outside the scene's folder are allowed.
    #[must_use]
    pub fn allows_outside(&self) -> bool {
        self.outside
    }

    /// Resolves `uri` (of `element` in the scene file `source`) to a data payload or a file
    /// path the confinement allows.
    pub fn resolve<'u>(
        &self,
        uri: &'u str,
        element: &str,
        source: &Path,
    ) -> Result<UriTarget<'u>, SceneError> {
        let refuse = |why: String| SceneError::Malformed {
            path: source.to_owned(),
            message: format!("{element}: uri {}: {why}", shown(uri)),
        };
        if let Some(rest) = uri.strip_prefix("data:") {
            let Some((media, payload)) = rest.split_once(',') else {
                return Err(refuse("data URI without a ',' before its payload".into()));
            };
            let Some(media_type) = media.strip_suffix(";base64") else {
                return Err(refuse("data URI is not base64".into()));
            };
            return Ok(UriTarget::Data {
                media_type,
                payload,
            });
        }
        let absolute = if let Some(path) = uri
            .strip_prefix("file://")
            .or_else(|| uri.strip_prefix("file:"))
        {
            Some(percent_decode(path).ok_or_else(|| refuse("bad percent-encoding".into()))?)
        } else if scheme(uri).is_some() {
            return Err(refuse(
                "unsupported scheme (only data: and relative paths are read)".into(),
            ));
        } else {
            None
        };
        let decoded = match absolute {
            Some(path) => path,
            None => percent_decode(uri).ok_or_else(|| refuse("bad percent-encoding".into()))?,
        };
        if decoded.is_empty() {
            return Err(refuse("empty path".into()));
        }
        if decoded.contains('\0') {
            return Err(refuse("path holds a NUL character".into()));
        }
        let path = Path::new(&decoded);
        let is_absolute = path.is_absolute() || path.has_root();
        if is_absolute && !self.outside {
            return Err(refuse(
                "absolute paths are refused (scene files may only read next to themselves; \
                 --allow-outside-paths allows it)"
                    .into(),
            ));
        }
        let joined = if is_absolute {
            path.to_owned()
        } else {
            let Some(root) = &self.root else {
                return Err(refuse(
                    "external file cannot be resolved (scene loaded from bytes, without a folder)"
                        .into(),
                ));
            };
            root.join(path)
        };
        let canonical = joined.canonicalize().map_err(|e| {
            refuse(format!(
                "cannot open {}: {}",
                shown(&joined.to_string_lossy()),
                e.kind()
            ))
        })?;
        if !self.outside {
            let root = self.root.as_deref().unwrap_or(Path::new("."));
            let root = root.canonicalize().map_err(|e| {
                refuse(format!(
                    "cannot resolve the scene's folder {}: {}",
                    shown(&root.to_string_lossy()),
                    e.kind()
                ))
            })?;
            if !canonical.starts_with(&root) {
                return Err(refuse(format!(
                    "resolves outside the scene's folder {} (--allow-outside-paths allows it)",
                    shown(&root.to_string_lossy())
                )));
            }
        }
        Ok(UriTarget::File(canonical))
    }

    /// Reads the file `uri` names, at most `max_bytes` of it; a `data:` URI is decoded whole
    /// (its bytes are already in the scene file, which bounds them). Errors name `element` of
    /// `source`.
    pub fn read(
        &self,
        uri: &str,
        max_bytes: u64,
        element: &str,
        source: &Path,
    ) -> Result<Vec<u8>, SceneError> {
        match self.resolve(uri, element, source)? {
            UriTarget::Data { payload, .. } => {
                let bytes = decode_base64(payload).ok_or_else(|| SceneError::Malformed {
                    path: source.to_owned(),
                    message: format!("{element}: data URI {} is not valid base64", shown(uri)),
                })?;
                Ok(bytes)
            }
            UriTarget::File(path) => read_regular_file(&path, max_bytes, element, source, uri),
        }
    }
}

/// Opens `path` only if it is a regular file and reads at most `max_bytes` of it.
fn read_regular_file(
    path: &Path,
    max_bytes: u64,
    element: &str,
    source: &Path,
    uri: &str,
) -> Result<Vec<u8>, SceneError> {
    let fail = |why: String| SceneError::Malformed {
        path: source.to_owned(),
        message: format!("{element}: uri {}: {why}", shown(uri)),
    };
    // Checked before opening: opening a FIFO for reading blocks until a writer comes.
    let meta = std::fs::metadata(path).map_err(|e| fail(format!("cannot open: {}", e.kind())))?;
    if !meta.is_file() {
        return Err(fail("not a regular file".into()));
    }
    let file = std::fs::File::open(path).map_err(|e| fail(format!("cannot open: {}", e.kind())))?;
    // And again on the open handle, in case the path was swapped in between.
    let opened = file
        .metadata()
        .map_err(|e| fail(format!("cannot read: {}", e.kind())))?;
    if !opened.is_file() {
        return Err(fail("not a regular file".into()));
    }
    let wanted = max_bytes.min(opened.len());
    let mut bytes = Vec::with_capacity(usize::try_from(wanted).unwrap_or(0));
    file.take(wanted)
        .read_to_end(&mut bytes)
        .map_err(|e| fail(format!("cannot read: {}", e.kind())))?;
    Ok(bytes)
}

/// The URI's scheme, if it has one (`scheme ":"` before any `/`, `?` or `#`; RFC 3986 3.1). A
/// relative reference cannot have a `:` in its first segment, so this is unambiguous.
fn scheme(uri: &str) -> Option<&str> {
    let colon = uri.find(':')?;
    let head = &uri[..colon];
    let valid = head.chars().next().is_some_and(|c| c.is_ascii_alphabetic())
        && head
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '+' | '-' | '.'));
    valid.then_some(head)
}

/// A URI or path for a message: at most 60 characters, control and non-ASCII characters
/// escaped (a URI is scene text, not to be echoed raw to a terminal).
#[must_use]
pub fn shown(text: &str) -> String {
    let cut: String = text.chars().take(60).collect();
    let mut out = format!("{cut:?}");
    if text.chars().count() > 60 {
        out.push_str("...");
    }
    out
}

/// Decodes `%XX` escapes; `None` if malformed or not UTF-8.
#[must_use]
pub fn percent_decode(s: &str) -> Option<String> {
    let bytes = s.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' {
            let hex = bytes.get(i + 1..i + 3)?;
            if !hex.iter().all(u8::is_ascii_hexdigit) {
                return None;
            }
            out.push(u8::from_str_radix(std::str::from_utf8(hex).ok()?, 16).ok()?);
            i += 3;
        } else {
            out.push(bytes[i]);
            i += 1;
        }
    }
    String::from_utf8(out).ok()
}

/// Standard base64 (RFC 4648, `=` padding optional, whitespace ignored, URL-safe letters
/// accepted); `None` if malformed. Decoded here rather than by the `gltf` crate, which pads to a
/// multiple of 4 and so would hide a buffer up to 3 bytes shorter than its byteLength.
#[must_use]
pub fn decode_base64(text: &str) -> Option<Vec<u8>> {
    let mut out = Vec::with_capacity(text.len() / 4 * 3);
    let (mut acc, mut bits) = (0u32, 0u32);
    let mut padding = false;
    for c in text.bytes() {
        let value = match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' | b'-' => 62,
            b'/' | b'_' => 63,
            b'=' => {
                padding = true;
                continue;
            }
            b' ' | b'\n' | b'\r' | b'\t' => continue,
            _ => return None,
        };
        if padding {
            return None;
        }
        acc = (acc << 6) | u32::from(value);
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
            acc &= (1 << bits) - 1;
        }
    }
    // Leftover bits must be zero padding of the last byte (at most 4 bits).
    (bits < 6 && acc == 0).then_some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_decodes_exact_lengths() {
        assert_eq!(decode_base64("AAEC").unwrap(), vec![0, 1, 2]);
        assert_eq!(decode_base64("AAE=").unwrap(), vec![0, 1]);
        assert_eq!(decode_base64("AAE").unwrap(), vec![0, 1]);
        assert_eq!(decode_base64("AA").unwrap(), vec![0]);
        assert!(decode_base64("A").is_none());
        assert!(decode_base64("AA=A").is_none());
        assert!(decode_base64("AB").is_none(), "non-zero leftover bits");
        assert_eq!(decode_base64("TWFu").unwrap(), b"Man");
        assert_eq!(decode_base64("TQ==").unwrap(), b"M");
        assert_eq!(decode_base64("").unwrap(), b"");
        assert!(decode_base64("T*==").is_none());
    }

    #[test]
    fn percent_decoding() {
        assert_eq!(percent_decode("a%20b.bin").unwrap(), "a b.bin");
        assert_eq!(percent_decode("%2e%2e/x").unwrap(), "../x");
        assert!(percent_decode("bad%2").is_none());
        assert!(percent_decode("bad%zz").is_none());
        assert!(percent_decode("%ff").is_none(), "not UTF-8");
        assert!(percent_decode("%+f").is_none());
    }

    #[test]
    fn schemes() {
        assert_eq!(scheme("http://x/y.bin"), Some("http"));
        assert_eq!(scheme("C:/x.bin"), Some("C"));
        assert_eq!(scheme("a/b:c.bin"), None, "':' after a '/' is a path");
        assert_eq!(scheme("plain.bin"), None);
        assert_eq!(scheme(":x"), None);
    }

    #[test]
    fn messages_escape_control_characters() {
        let text = shown("a\u{1b}[31mred\nline");
        assert!(!text.contains('\u{1b}') && !text.contains('\n'), "{text}");
        assert!(shown(&"x".repeat(100)).ends_with("..."));
    }

    #[test]
    fn data_uris_resolve_without_a_folder() {
        let access = FileAccess::embedded_only();
        let target = access
            .resolve(
                "data:image/png;base64,AAEC",
                "images[0]",
                Path::new("s.gltf"),
            )
            .unwrap();
        assert_eq!(
            target,
            UriTarget::Data {
                media_type: "image/png",
                payload: "AAEC"
            }
        );
        let e = access
            .resolve("data:text/plain,hello", "buffers[0]", Path::new("s.gltf"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("not base64"), "{e}");
    }
}
