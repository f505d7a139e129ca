//! A mesh primitive read into polygons: positions, normals and texture coordinates, triangle
//! pairs merged into quads where they form one.

use glam::{Vec2, Vec3};
use gltf::accessor::{DataType, Dimensions};
use gltf::mesh::Mode;

use super::accessors::{index_decoder, le_f32, read_accessor};
use super::validate::invalid;
use super::{MAX_TRIANGLES, MERGE_NORMAL_TOLERANCE};
use crate::rgb::Rgb;
use crate::scene::texture::BaseTexture;
use crate::scene::{Polygon, SceneError};

/// A primitive's triangles in its own space, read once and shared by all instances.
pub(super) struct LocalPrimitive {
    pub(super) positions: Vec<Vec3>,
    pub(super) triangles: Vec<[u32; 3]>,
    /// `TEXCOORD_0` and `TEXCOORD_1`, where present.
    pub(super) texcoords: [Option<Vec<Vec2>>; 2],
    /// `NORMAL`, where present.
    pub(super) normals: Option<Vec<Vec3>>,
}

impl LocalPrimitive {
    /// Texture coordinate set `set`, if there is one and the primitive has it.
    pub(super) fn texcoord_set(&self, set: Option<u32>) -> Option<&Vec<Vec2>> {
        set.and_then(|s| self.texcoords.get(s as usize)).and_then(|t| t.as_ref())
    }
}

/// Texture coordinate set `set` of a primitive (float, or normalised unsigned bytes or shorts).
pub(super) fn read_texcoords(
    prim: &gltf::Primitive,
    set: u32,
    buffers: &[Vec<u8>],
    what: &str,
    budget: &mut usize,
    vertices: usize,
) -> Result<Option<Vec<Vec2>>, SceneError> {
    let Some(acc) = prim.get(&gltf::Semantic::TexCoords(set)) else {
        return Ok(None);
    };
    let uv = match (acc.dimensions(), acc.data_type()) {
        (Dimensions::Vec2, DataType::F32) => {
            read_accessor(&acc, buffers, what, budget, 8, Vec2::ZERO, &|b| Vec2::new(le_f32(b, 0), le_f32(b, 4)))?
        }
        (Dimensions::Vec2, DataType::U8) => {
            read_accessor(&acc, buffers, what, budget, 2, Vec2::ZERO, &|b| Vec2::new(b[0] as f32, b[1] as f32) / 255.0)?
        }
        (Dimensions::Vec2, DataType::U16) => read_accessor(&acc, buffers, what, budget, 4, Vec2::ZERO, &|b| {
            Vec2::new(u16::from_le_bytes([b[0], b[1]]) as f32, u16::from_le_bytes([b[2], b[3]]) as f32) / 65535.0
        })?,
        (d, t) => {
            return Err(invalid(format!(
                "{what}: TEXCOORD_{set} must be VEC2 of FLOAT or normalised UNSIGNED_BYTE/SHORT, found {d:?} of {t:?}"
            )))
        }
    };
    if uv.len() < vertices {
        return Err(invalid(format!("{what}: TEXCOORD_{set} has {} of {vertices} vertices", uv.len())));
    }
    if uv.iter().any(|t| !t.is_finite()) {
        return Err(invalid(format!("{what}: TEXCOORD_{set} has a non-finite coordinate")));
    }
    Ok(Some(uv))
}

/// Reads one primitive; `Ok(None)` (with a warning) when it is not a surface.
pub(super) fn read_primitive(
    prim: &gltf::Primitive,
    buffers: &[Vec<u8>],
    what: &str,
    warnings: &mut Vec<String>,
    budget: &mut usize,
) -> Result<Option<LocalPrimitive>, SceneError> {
    let mode = prim.mode();
    if !matches!(mode, Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan) {
        warnings.push(format!("{what}: mode {mode:?} is not a surface; skipped"));
        return Ok(None);
    }
    let Some(pos) = prim.get(&gltf::Semantic::Positions) else {
        warnings.push(format!("{what}: no POSITION attribute; skipped"));
        return Ok(None);
    };
    if pos.data_type() != DataType::F32 || pos.dimensions() != Dimensions::Vec3 {
        return Err(invalid(format!(
            "{what}: POSITION must be VEC3 of FLOAT, found {:?} of {:?}",
            pos.dimensions(),
            pos.data_type()
        )));
    }
    let positions = read_accessor(&pos, buffers, what, budget, 12, Vec3::ZERO, &|b| {
        Vec3::new(le_f32(b, 0), le_f32(b, 4), le_f32(b, 8))
    })?;
    if let Some(i) = positions.iter().position(|p| !p.is_finite()) {
        return Err(invalid(format!("{what}: vertex {i} has a non-finite position")));
    }
    let indices = match prim.indices() {
        Some(acc) => {
            let (size, decode) = index_decoder(match (acc.dimensions(), acc.data_type()) {
                (Dimensions::Scalar, DataType::U8) => 1,
                (Dimensions::Scalar, DataType::U16) => 2,
                (Dimensions::Scalar, DataType::U32) => 4,
                (d, t) => {
                    return Err(invalid(format!(
                        "{what}: indices must be SCALAR unsigned integers, found {d:?} of {t:?}"
                    )))
                }
            });
            let indices = read_accessor(&acc, buffers, what, budget, size, 0, &decode)?;
            if let Some(&i) = indices.iter().find(|&&i| i as usize >= positions.len()) {
                return Err(invalid(format!("{what}: index {i} past {} vertices", positions.len())));
            }
            indices
        }
        None => (0..positions.len() as u32).collect(),
    };
    let n = match mode {
        Mode::Triangles => indices.len() / 3,
        _ => indices.len().saturating_sub(2),
    };
    if n > MAX_TRIANGLES {
        return Err(SceneError::TooLarge(format!("{what}: {n} triangles (at most {MAX_TRIANGLES})")));
    }
    let v = &indices;
    let triangles = (0..n)
        .map(|i| match mode {
            Mode::Triangles => [v[3 * i], v[3 * i + 1], v[3 * i + 2]],
            // glTF 2.0, 3.7.2.1: strip triangle i is (i, i + 1 + i%2, i + 2 - i%2); fan is (i+1, i+2, 0).
            Mode::TriangleStrip => [v[i], v[i + 1 + i % 2], v[i + 2 - i % 2]],
            _ => [v[i + 1], v[i + 2], v[0]],
        })
        .collect();
    let texcoords = [
        read_texcoords(prim, 0, buffers, what, budget, positions.len())?,
        read_texcoords(prim, 1, buffers, what, budget, positions.len())?,
    ];
    let normals = match prim.get(&gltf::Semantic::Normals) {
        Some(acc) if acc.data_type() == DataType::F32 && acc.dimensions() == Dimensions::Vec3 => {
            let n = read_accessor(&acc, buffers, what, budget, 12, Vec3::ZERO, &|b| {
                Vec3::new(le_f32(b, 0), le_f32(b, 4), le_f32(b, 8))
            })?;
            (n.len() >= positions.len() && n.iter().all(|v| v.is_finite())).then_some(n)
        }
        _ => None,
    };
    if prim.get(&gltf::Semantic::Normals).is_some() && normals.is_none() {
        warnings.push(format!("{what}: NORMAL is not VEC3 of finite FLOATs for every vertex; flat shading"));
    }
    Ok(Some(LocalPrimitive { positions, triangles, texcoords, normals }))
}

// ---------------------------------------------------------------------------------------------
// Quads
// ---------------------------------------------------------------------------------------------

/// The quad two consecutive triangles make when they share an edge, are coplanar and their
/// union is convex; corners counter-clockwise from the front, starting at `a[0]`.
pub(super) fn merge_quad(a: &Polygon, b: &Polygon) -> Option<[Vec3; 4]> {
    if (a.normal - b.normal).length() > MERGE_NORMAL_TOLERANCE {
        return None;
    }
    let (ta, tb) = (a.corners(), b.corners());
    for i in 0..3 {
        let (p, q, r) = (ta[i], ta[(i + 1) % 3], ta[(i + 2) % 3]);
        for j in 0..3 {
            // Consistently wound neighbours run their shared edge in opposite directions.
            if tb[j] == q && tb[(j + 1) % 3] == p {
                let s = tb[(j + 2) % 3];
                let mut quad = [p, s, q, r];
                quad.rotate_left([0, 3, 2][i]);
                return is_convex(&quad, a.normal).then_some(quad);
            }
        }
    }
    None
}

/// The texture coordinates of quad `q` merged from triangles `a` and `b` (each corner's from the
/// triangle that has it). With a texture, only where one affine map carries the whole quad to
/// its coordinates (else the quad's bilinear map would bend the texture): `None` keeps the
/// triangles apart.
pub(super) fn quad_texcoords(a: &Polygon, b: &Polygon, q: &[Vec3; 4], textured: bool) -> Option<[Vec2; 4]> {
    let uv = quad_corner_values(a, b, q, |p| p.texcoords)?;
    if !textured {
        return Some(uv);
    }
    // Triangle a's affine map from the plane to texture coordinates, applied to the corner of
    // b that a does not have.
    let [p0, p1, p2] = [a.vertices[0], a.vertices[1], a.vertices[2]];
    let [t0, t1, t2] = [a.texcoords[0], a.texcoords[1], a.texcoords[2]];
    let (e1, e2) = (p1 - p0, p2 - p0);
    let (d11, d12, d22) = (e1.dot(e1), e1.dot(e2), e2.dot(e2));
    let det = d11 * d22 - d12 * d12;
    if det.abs() < f32::MIN_POSITIVE {
        return None;
    }
    let scale = (t1 - t0).length().max((t2 - t0).length()).max(1e-6);
    for (k, &p) in q.iter().enumerate() {
        let r = p - p0;
        let (r1, r2) = (r.dot(e1), r.dot(e2));
        let (s, t) = ((d22 * r1 - d12 * r2) / det, (d11 * r2 - d12 * r1) / det);
        let predicted = t0 + (t1 - t0) * s + (t2 - t0) * t;
        if (predicted - uv[k]).length() > 1e-4 * scale {
            return None;
        }
    }
    Some(uv)
}

/// Per-corner values (`of` a polygon) of quad `q` merged from triangles `a` and `b`, each
/// corner's from the triangle that has it.
pub(super) fn quad_corner_values<T: Copy>(
    a: &Polygon,
    b: &Polygon,
    q: &[Vec3; 4],
    of: impl Fn(&Polygon) -> [T; 4],
) -> Option<[T; 4]> {
    let find = |p: Vec3| {
        let from = |t: &Polygon| t.corners().iter().position(|&c| c == p).map(|k| of(t)[k]);
        from(a).or_else(|| from(b))
    };
    Some([find(q[0])?, find(q[1])?, find(q[2])?, find(q[3])?])
}

/// Polygon `p`'s mean of texture `t` over its own texture coordinates, over the texture's
/// mean: its tint.
pub(super) fn footprint_tint(p: &Polygon, t: &BaseTexture) -> Rgb {
    t.mean_over(p, crate::scene::texture::stratified(8, p.is_triangle())).ratio(t.texture.mean)
}

/// Every corner turns left about `n` by a clear margin (no reflex or straight corners).
pub(super) fn is_convex(quad: &[Vec3; 4], n: Vec3) -> bool {
    (0..4).all(|k| {
        let e1 = quad[(k + 1) % 4] - quad[k];
        let e2 = quad[(k + 2) % 4] - quad[(k + 1) % 4];
        e1.cross(e2).dot(n) > 1e-5 * e1.length() * e2.length()
    })
}

// ---------------------------------------------------------------------------------------------
// The walk over the scene
// ---------------------------------------------------------------------------------------------
