//! What is checked of a file before the gltf crate reads it (which panics or overflows on
//! some malformed input), and the one-line messages of what is refused.

use crate::scene::SceneError;

/// A file that is neither glTF JSON (an object, so `{` after any white space and byte-order
/// mark) nor GLB (the magic `glTF`) is said to be so, naming what it looks like: the JSON
/// parser's "expected value at line 1" says nothing to someone who sent a PNG.
pub(super) fn check_kind(bytes: &[u8]) -> Result<(), SceneError> {
    let text = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
    let first = text.iter().find(|b| !b.is_ascii_whitespace());
    if bytes.starts_with(b"glTF") || first == Some(&b'{') {
        return Ok(());
    }
    let looks = [
        (&b"\x89PNG"[..], "a PNG image"),
        (b"\xFF\xD8\xFF", "a JPEG image"),
        (b"v/1\x01", "an OpenEXR image"),
        (b"PK\x03\x04", "a ZIP archive"),
        (b"\x1F\x8B", "a gzip file"),
        (b"Kaydara FBX", "an FBX file"),
        (b"solid", "an STL file"),
    ];
    let what = match looks.iter().find(|(magic, _)| text.starts_with(magic)) {
        Some((_, what)) => format!("it looks like {what}"),
        None if first.is_none() => "it is empty or white space".to_string(),
        None => "it does not start with '{' or the bytes \"glTF\"".to_string(),
    };
    Err(SceneError::Format(format!("not a glTF 2.0 file (JSON) or GLB: {what}")))
}

/// A GLB's header and first chunk header, checked before the gltf crate reads them: it subtracts
/// the header's size from the declared length unchecked (an overflow panic in builds with
/// overflow checks, found by `fuzz/`).
pub(super) fn check_glb_header(bytes: &[u8]) -> Result<(), SceneError> {
    if !bytes.starts_with(b"glTF") {
        return Ok(());
    }
    let word = |at: usize| bytes.get(at..at + 4).map(|w| u32::from_le_bytes([w[0], w[1], w[2], w[3]]));
    let bad = |why: String| Err(SceneError::Format(format!("GLB: {why}")));
    let (Some(version), Some(length), Some(json_length)) = (word(4), word(8), word(12)) else {
        return bad(format!("{} bytes is shorter than the 20-byte header", bytes.len()));
    };
    if version != 2 {
        return bad(format!("version {version}, only 2 is supported"));
    }
    let length = length as usize;
    if length < 20 || length > bytes.len() {
        return bad(format!("the header says {length} bytes, the file has {}", bytes.len()));
    }
    if json_length as usize > length - 20 {
        return bad(format!("the JSON chunk says {json_length} bytes, past the file's {length}"));
    }
    Ok(())
}

/// An extension the file requires that trirad cannot read, named with what to do about it
/// (before validation, which would report the data the extension holds as missing).
pub(super) fn check_required_extensions(root: &gltf::json::Root) -> Result<(), SceneError> {
    let Some(ext) = root
        .extensions_required
        .iter()
        .find(|e| !gltf::json::extensions::ENABLED_EXTENSIONS.contains(&e.as_str()))
    else {
        return Ok(());
    };
    let advice = match ext.as_str() {
        "KHR_draco_mesh_compression" | "EXT_meshopt_compression" => {
            "compressed meshes are not supported; export without mesh compression"
        }
        "KHR_mesh_quantization" => "quantized attributes are not supported; export with float attributes",
        "KHR_technique_webgl" | "KHR_materials_common" => {
            "glTF 1.0 material techniques are not supported; convert the materials to glTF 2.0 PBR"
        }
        _ => "it is not supported; export without it",
    };
    Err(SceneError::Format(format!("the file requires the extension {ext}: {advice}")))
}

/// The validator of gltf-json 1.4 indexes the accessor a primitive's POSITION names before it
/// checks that the index is in range, and panics: check it first (found by `fuzz/`).
pub(super) fn check_position_accessors(root: &gltf::json::Root) -> Result<(), SceneError> {
    for (m, mesh) in root.meshes.iter().enumerate() {
        for (p, primitive) in mesh.primitives.iter().enumerate() {
            for index in primitive.attributes.values() {
                if index.value() >= root.accessors.len() {
                    return Err(SceneError::Format(format!(
                        "invalid glTF: meshes[{m}].primitives[{p}] names accessor {} of {}",
                        index.value(),
                        root.accessors.len()
                    )));
                }
            }
        }
    }
    Ok(())
}

/// The parser's error on one line: a validation report names its first few problems and counts
/// the rest (a document with a thousand broken references would otherwise give a page).
pub(super) fn parse_error(e: gltf::Error) -> String {
    const SHOWN: usize = 3;
    match e {
        gltf::Error::Validation(problems) => {
            let first: Vec<String> =
                problems.iter().take(SHOWN).map(|(path, err)| format!("{path}: {err}")).collect();
            let more = problems.len().saturating_sub(SHOWN);
            let tail = if more > 0 { format!(" (and {more} more)") } else { String::new() };
            format!("invalid glTF: {}{tail}", first.join("; "))
        }
        other => shorten(&other.to_string().replace('\n', " "), 300),
    }
}

/// `text` cut to at most about `max` characters, keeping its start and end (where a parser's
/// message says the line and column): a document's own strings, quoted in an error, can be
/// megabytes long.
pub(super) fn shorten(text: &str, max: usize) -> String {
    let n = text.chars().count();
    if n <= max {
        return text.to_string();
    }
    let head: String = text.chars().take(max * 2 / 3).collect();
    let tail: String = text.chars().skip(n - max / 4).collect();
    format!("{head} … {tail}")
}

/// `kind "name"` or `kind index` for messages.
pub(super) fn label(kind: &str, index: usize, name: Option<&str>) -> String {
    match name {
        Some(n) if !n.is_empty() => format!("{kind} \"{}\"", shorten(n, 60)),
        _ => format!("{kind} {index}"),
    }
}

pub(super) fn invalid(msg: String) -> SceneError {
    SceneError::Invalid(msg)
}

// ---------------------------------------------------------------------------------------------
// Accessors
// ---------------------------------------------------------------------------------------------
