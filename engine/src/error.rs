//! Errors at the boundaries: scene files, images, settings. Messages name the file, the element
//! and the value, so one line tells a user what to fix.

use std::path::PathBuf;

/// What can go wrong loading or validating a scene.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The file could not be read.
    #[error("{path}: cannot read: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The glTF is malformed (JSON, buffers, references).
    #[error("{path}: malformed glTF: {message}")]
    Malformed {
        /// The file.
        path: PathBuf,
        /// What is wrong, naming the element.
        message: String,
    },
    /// A value is out of its valid range.
    #[error("{path}: {element}: {message}")]
    Invalid {
        /// The file (or built-in scene name).
        path: PathBuf,
        /// The element, e.g. `meshes[2] "Duck" primitive 0 POSITION[17]`.
        element: String,
        /// What is wrong with which value.
        message: String,
    },
    /// No such built-in scene, and not a file either.
    #[error("unknown scene {name:?}: not a .gltf/.glb file nor a built-in scene ({known})")]
    Unknown {
        /// The name given.
        name: String,
        /// The built-in names.
        known: String,
    },
}

/// What can go wrong with images (output, references).
#[derive(Debug, thiserror::Error)]
pub enum ImageError {
    /// Could not encode or write.
    #[error("{path}: cannot write image: {message}")]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        message: String,
    },
    /// Could not read or decode.
    #[error("{path}: cannot read image: {message}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        message: String,
    },
    /// The reference does not match the render.
    #[error("{path}: reference is {found}, render is {expected}")]
    SizeMismatch {
        /// The reference file.
        path: PathBuf,
        /// Render size `WxH`.
        expected: String,
        /// Reference size `WxH`.
        found: String,
    },
}
