//! The sample scenes of `scenes/`, embedded in the binary (placeholder until they land).

/// Names of the sample scenes.
pub fn names() -> Vec<&'static str> {
    Vec::new()
}

/// The glTF bytes of sample scene `name`.
pub fn get(_name: &str) -> Option<&'static [u8]> {
    None
}
