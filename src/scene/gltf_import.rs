//! glTF 2.0 import (placeholder until the importer lands).

use std::path::Path;

use super::{Scene, SceneError};

/// Import a `.gltf` or `.glb` file; external `uri`s resolve inside the file's own folder only.
pub fn load_path(path: &Path) -> Result<Scene, SceneError> {
    Err(SceneError::Io { path: path.display().to_string(), reason: "importer not written yet".into() })
}

/// Import a self-contained glTF (`.glb`, or JSON with data URIs) from memory.
pub fn load_slice(_bytes: &[u8]) -> Result<Scene, SceneError> {
    Err(SceneError::Format("importer not written yet".into()))
}
