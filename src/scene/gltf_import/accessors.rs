//! Reading accessors: buffer views, strides, sparse values and index formats, each bounds
//! checked so that a hostile file is an error, never a panic.

use gltf::accessor::sparse::IndexType;

use super::validate::invalid;
use super::MAX_ACCESSOR_ELEMENTS;
use crate::scene::SceneError;

pub(super) fn view_slice<'b>(
    view: &gltf::buffer::View,
    buffers: &'b [Vec<u8>],
    what: &str,
) -> Result<&'b [u8], SceneError> {
    let index = view.buffer().index();
    let buffer = buffers.get(index).ok_or_else(|| invalid(format!("{what}: buffer {index} is missing")))?;
    let end = view.offset().checked_add(view.length());
    end.and_then(|end| buffer.get(view.offset()..end)).ok_or_else(|| {
        invalid(format!(
            "{what}: buffer view {} (bytes {} + {}) runs past the end of buffer {index} ({} bytes)",
            view.index(),
            view.offset(),
            view.length(),
            buffer.len()
        ))
    })
}

/// `count` elements of `size` bytes every `stride` bytes from `offset`, checked before reading.
pub(super) fn strided<T>(
    bytes: &[u8],
    offset: usize,
    count: usize,
    stride: usize,
    size: usize,
    what: &str,
    decode: &dyn Fn(&[u8]) -> T,
) -> Result<Vec<T>, SceneError> {
    if count == 0 {
        return Ok(Vec::new());
    }
    let needed =
        (count - 1).checked_mul(stride).and_then(|n| n.checked_add(size)).and_then(|n| n.checked_add(offset));
    match needed {
        Some(n) if n <= bytes.len() => {}
        _ => {
            return Err(invalid(format!(
                "{what}: {count} elements of {size} bytes (stride {stride}, offset {offset}) do not fit in its {} byte buffer view",
                bytes.len()
            )))
        }
    }
    Ok((0..count).map(|i| decode(&bytes[offset + i * stride..offset + i * stride + size])).collect())
}

/// The elements of an accessor (dense or sparse), each `size` bytes decoded by `decode`.
pub(super) fn read_accessor<T: Copy>(
    accessor: &gltf::Accessor,
    buffers: &[Vec<u8>],
    what: &str,
    budget: &mut usize,
    size: usize,
    zero: T,
    decode: &dyn Fn(&[u8]) -> T,
) -> Result<Vec<T>, SceneError> {
    let count = accessor.count();
    *budget = budget.checked_sub(count).ok_or_else(|| {
        SceneError::TooLarge(format!(
            "{what}: accessor {} ({count} elements) brings the scene past {MAX_ACCESSOR_ELEMENTS} accessor elements",
            accessor.index()
        ))
    })?;
    let mut out = match accessor.view() {
        Some(view) => {
            let stride = view.stride().unwrap_or(size);
            if stride < size {
                return Err(invalid(format!(
                    "{what}: byteStride {stride} is shorter than one {size} byte element"
                )));
            }
            strided(view_slice(&view, buffers, what)?, accessor.offset(), count, stride, size, what, decode)?
        }
        None => vec![zero; count],
    };
    if let Some(sparse) = accessor.sparse() {
        let n = sparse.count();
        if n > count {
            return Err(invalid(format!("{what}: {n} sparse substitutes for {count} elements")));
        }
        let indices = sparse.indices();
        let (isize, idecode) = index_decoder(match indices.index_type() {
            IndexType::U8 => 1,
            IndexType::U16 => 2,
            IndexType::U32 => 4,
        });
        let at = strided(
            view_slice(&indices.view(), buffers, what)?,
            indices.offset(),
            n,
            isize,
            isize,
            what,
            &idecode,
        )?;
        let values = sparse.values();
        let vals = strided(
            view_slice(&values.view(), buffers, what)?,
            values.offset(),
            n,
            size,
            size,
            what,
            decode,
        )?;
        for (i, v) in at.into_iter().zip(vals) {
            *out.get_mut(i as usize)
                .ok_or_else(|| invalid(format!("{what}: sparse index {i} past {count} elements")))? = v;
        }
    }
    Ok(out)
}

/// Element size and little-endian decoder of unsigned indices of `size` bytes (1, 2 or 4).
pub(super) fn index_decoder(size: usize) -> (usize, fn(&[u8]) -> u32) {
    match size {
        1 => (1, |b| b[0] as u32),
        2 => (2, |b| u16::from_le_bytes([b[0], b[1]]) as u32),
        _ => (4, |b| u32::from_le_bytes([b[0], b[1], b[2], b[3]])),
    }
}

pub(super) fn le_f32(b: &[u8], at: usize) -> f32 {
    f32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}
