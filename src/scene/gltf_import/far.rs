//! A scene far from its origin is moved to it before its coordinates drop to single precision.

use glam::{DMat4, DVec3, Mat4};

use super::{MAX_NODE_DEPTH, MAX_NODE_INSTANCES};

/// How many of its own sizes (bounding-box diagonals) from the origin a scene's centre may be
/// before the importer moves the scene to the origin.
const FAR_SIZES: f64 = 8.0;

/// The centre of `scene`'s bounds when it lies more than [`FAR_SIZES`] of their diagonal from the
/// origin, from the position accessors' `min`/`max` under the nodes' transforms (in f64). A
/// Cornell box 1800 of its sizes away (10^4 m off) came out 16% off with its corners rounded at
/// f32; moved, radiance is the same, as the renderer does not depend on where a scene stands.
/// `None` too where the bounds cannot be read (the import then reports what is wrong).
pub(super) fn far_centre(scene: &gltf::Scene) -> Option<DVec3> {
    fn corner(v: Option<gltf::json::Value>) -> Option<DVec3> {
        let a = v?;
        let a = a.as_array()?;
        let c = |i: usize| a.get(i).and_then(|x| x.as_f64());
        Some(DVec3::new(c(0)?, c(1)?, c(2)?))
    }
    fn walk(
        node: &gltf::Node,
        parent: DMat4,
        depth: usize,
        seen: &mut usize,
        b: &mut (DVec3, DVec3),
    ) -> Option<()> {
        *seen += 1;
        if depth > MAX_NODE_DEPTH || *seen > MAX_NODE_INSTANCES {
            return None;
        }
        let world = parent * Mat4::from_cols_array_2d(&node.transform().matrix()).as_dmat4();
        for prim in node.mesh().iter().flat_map(|m| m.primitives()) {
            let Some(acc) = prim.get(&gltf::Semantic::Positions) else { continue };
            let (Some(lo), Some(hi)) = (corner(acc.min()), corner(acc.max())) else { continue };
            for k in 0..8 {
                let p = DVec3::new(
                    if k & 1 == 0 { lo.x } else { hi.x },
                    if k & 2 == 0 { lo.y } else { hi.y },
                    if k & 4 == 0 { lo.z } else { hi.z },
                );
                let q = world.transform_point3(p);
                b.0 = b.0.min(q);
                b.1 = b.1.max(q);
            }
        }
        for child in node.children() {
            walk(&child, world, depth + 1, seen, b)?;
        }
        Some(())
    }
    let mut b = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
    let mut seen = 0;
    for node in scene.nodes() {
        walk(&node, DMat4::IDENTITY, 1, &mut seen, &mut b)?;
    }
    let (centre, size) = (0.5 * (b.0 + b.1), (b.1 - b.0).length());
    (centre.is_finite() && size.is_finite() && centre.length() > FAR_SIZES * size).then_some(centre)
}
