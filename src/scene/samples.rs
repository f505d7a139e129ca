//! The sample scenes of `scenes/`, embedded in the binary so they work from any folder and in
//! the container. `scenes/make_scenes.py` writes them; each is one self-contained `.gltf`.

/// Every sample scene: its name (the file name without `.gltf`) and its bytes.
const SAMPLES: &[(&str, &[u8])] = &[
    ("cornell", include_bytes!("../../scenes/cornell.gltf")),
    ("fig9-alpha25", include_bytes!("../../scenes/fig9-alpha25.gltf")),
    ("fig9-alpha100", include_bytes!("../../scenes/fig9-alpha100.gltf")),
    ("fig9-alpha500", include_bytes!("../../scenes/fig9-alpha500.gltf")),
    ("fig6-parallel", include_bytes!("../../scenes/fig6-parallel.gltf")),
    ("fig6-perpendicular", include_bytes!("../../scenes/fig6-perpendicular.gltf")),
    ("fig6-oriented", include_bytes!("../../scenes/fig6-oriented.gltf")),
    ("cube-slabs", include_bytes!("../../scenes/cube-slabs.gltf")),
];

/// Names of the sample scenes, in a fixed order (the file names in `scenes/` without `.gltf`).
pub fn names() -> Vec<&'static str> {
    SAMPLES.iter().map(|(name, _)| *name).collect()
}

/// The glTF bytes of sample scene `name` (self-contained: load them with
/// [`load_slice`](super::load_slice)), or `None` when there is no such sample.
pub fn get(name: &str) -> Option<&'static [u8]> {
    SAMPLES.iter().find(|(n, _)| *n == name).map(|(_, bytes)| *bytes)
}
