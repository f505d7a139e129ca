//! Buffers, images and external files: data URIs, GLB blobs, and side files resolved inside
//! the scene's own folder only.

use std::path::Path;

use super::accessors::view_slice;
use super::validate::{invalid, label};
use super::{Origin, MAX_TEXTURE_PIXELS, MAX_TEXTURE_SIDE};
use crate::rgb::Rgb;
use crate::scene::texture::Texture;
use crate::scene::SceneError;

pub(super) fn load_buffers(
    doc: &gltf::Document,
    mut blob: Option<Vec<u8>>,
    origin: Origin,
) -> Result<Vec<Vec<u8>>, SceneError> {
    let mut out = Vec::new();
    for buffer in doc.buffers() {
        let what = label("buffer", buffer.index(), buffer.name());
        let data = match buffer.source() {
            gltf::buffer::Source::Bin => blob
                .take()
                .ok_or_else(|| invalid(format!("{what}: the GLB binary chunk it refers to is missing")))?,
            gltf::buffer::Source::Uri(uri) => fetch_uri(uri, origin, &what)?,
        };
        if data.len() < buffer.length() {
            return Err(invalid(format!(
                "{what}: {} bytes, but its byteLength says {}",
                data.len(),
                buffer.length()
            )));
        }
        out.push(data);
    }
    Ok(out)
}

/// The bytes of a data URI, or of a file inside the scene's folder.
pub(super) fn fetch_uri(uri: &str, origin: Origin, what: &str) -> Result<Vec<u8>, SceneError> {
    if uri.starts_with("data:") {
        // With no base path the gltf crate only decodes data URIs: it never reads files.
        return gltf::buffer::Data::from_source(gltf::buffer::Source::Uri(uri), None)
            .map(|d| d.0)
            .map_err(|e| invalid(format!("{what}: bad data URI: {e}")));
    }
    let folder = match origin {
        Origin::Folder(folder) => folder,
        Origin::Upload => {
            return Err(invalid(format!(
            "{what}: external uri \"{}\" in an upload; uploads must be self-contained (.glb or data URIs)",
            short(uri)
        )))
        }
    };
    let relative =
        percent_decode(uri).ok_or_else(|| invalid(format!("{what}: bad uri \"{}\"", short(uri))))?;
    let refuse = |why: &str| invalid(format!("{what}: uri \"{}\" refused: {why}", short(uri)));
    if relative.is_empty() {
        return Err(refuse("empty"));
    }
    if relative.contains(':') {
        return Err(refuse(
            "only data URIs and paths inside the scene's folder are allowed (no file: or other schemes)",
        ));
    }
    if relative.starts_with('/') || relative.starts_with('\\') || Path::new(&relative).is_absolute() {
        return Err(refuse("absolute paths are not allowed"));
    }
    if relative.split(['/', '\\']).any(|c| c == "..") {
        return Err(refuse("\"..\" is not allowed: files must be inside the scene's folder"));
    }
    let label = format!("{what} \"{}\"", short(uri));
    let io = |e: std::io::Error| SceneError::Io { path: label.clone(), reason: e.to_string() };
    let file = folder.join(&relative);
    let (root, real) = (folder.canonicalize().map_err(io)?, file.canonicalize().map_err(io)?);
    // A symbolic link inside the folder must not lead out of it either.
    if !real.starts_with(&root) {
        return Err(refuse("it leads outside the scene's folder"));
    }
    read_file(&real, &label)
}

/// A uri cut to a length fit for a message.
pub(super) fn short(uri: &str) -> String {
    if uri.chars().count() <= 80 {
        uri.to_string()
    } else {
        format!("{}...", uri.chars().take(77).collect::<String>())
    }
}

/// `%XX` decoding of a relative uri; `None` when malformed or not UTF-8.
pub(super) fn percent_decode(uri: &str) -> Option<String> {
    let bytes = uri.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' {
            let hex = std::str::from_utf8(bytes.get(i + 1..i + 3)?).ok()?;
            out.push(u8::from_str_radix(hex, 16).ok()?);
            i += 3;
        } else {
            out.push(bytes[i]);
            i += 1;
        }
    }
    String::from_utf8(out).ok()
}

/// A base colour texture decoded to linear RGB (it is sRGB-encoded).
pub(super) fn decode_texture(
    image: &gltf::Image,
    buffers: &[Vec<u8>],
    origin: Origin,
    pixel_budget: &mut u64,
) -> Result<Texture, String> {
    let what = label("image", image.index(), image.name());
    let encoded = match image.source() {
        gltf::image::Source::View { view, .. } => {
            view_slice(&view, buffers, &what).map_err(|e| e.to_string())?.to_vec()
        }
        gltf::image::Source::Uri { uri, .. } => fetch_uri(uri, origin, &what).map_err(|e| e.to_string())?,
    };
    let reader = || {
        image::ImageReader::new(std::io::Cursor::new(&encoded[..]))
            .with_guessed_format()
            .map_err(|e| format!("{what}: {e}"))
    };
    // The header first: the size decides whether the pixels are worth decoding at all.
    let (width, height) = reader()?.into_dimensions().map_err(|e| format!("{what}: {e}"))?;
    let pixels = width as u64 * height as u64;
    if width > MAX_TEXTURE_SIDE || height > MAX_TEXTURE_SIDE || pixels > *pixel_budget {
        return Err(format!(
            "{what}: {width}x{height} is over the limits ({MAX_TEXTURE_SIDE} a side, {MAX_TEXTURE_PIXELS} pixels a scene)"
        ));
    }
    *pixel_budget -= pixels;
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(MAX_TEXTURE_SIDE);
    limits.max_image_height = Some(MAX_TEXTURE_SIDE);
    limits.max_alloc = Some(256 << 20);
    let mut reader = reader()?;
    reader.limits(limits);
    let decoded = reader.decode().map_err(|e| format!("{what}: {e}"))?;
    let has_alpha = decoded.color().has_alpha();
    let decoded = decoded.into_rgba8();
    let lut: Vec<f64> = (0..256)
        .map(|v| {
            let c = v as f64 / 255.0;
            if c <= 0.04045 {
                c / 12.92
            } else {
                ((c + 0.055) / 1.055).powf(2.4)
            }
        })
        .collect();
    let texels = decoded
        .pixels()
        .map(|p| {
            Rgb::new(lut[p.0[0] as usize] as f32, lut[p.0[1] as usize] as f32, lut[p.0[2] as usize] as f32)
        })
        .collect();
    let mut texture = Texture::new(decoded.width(), decoded.height(), texels);
    if has_alpha {
        texture.alpha = decoded.pixels().map(|p| f32::from(p.0[3]) / 255.0).collect();
    }
    Ok(texture)
}

/// Largest scene, buffer or image file read from disk.
const MAX_FILE_BYTES: u64 = 1 << 31;

/// A regular file of at most [`MAX_FILE_BYTES`] (a device or a pipe could read forever).
pub(super) fn read_file(path: &Path, what: &str) -> Result<Vec<u8>, SceneError> {
    use std::io::Read;
    let io = |e: std::io::Error| SceneError::Io { path: what.to_string(), reason: e.to_string() };
    let file = std::fs::File::open(path).map_err(io)?;
    if !file.metadata().map_err(io)?.is_file() {
        return Err(SceneError::Io { path: what.to_string(), reason: "not a regular file".into() });
    }
    let mut bytes = Vec::new();
    file.take(MAX_FILE_BYTES + 1).read_to_end(&mut bytes).map_err(io)?;
    if bytes.len() as u64 > MAX_FILE_BYTES {
        return Err(SceneError::TooLarge(format!("{what} is larger than {MAX_FILE_BYTES} bytes")));
    }
    Ok(bytes)
}
