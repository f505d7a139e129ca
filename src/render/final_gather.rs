//! The final gather (Lischinski, Smits and Greenberg 1994; Christensen 1995, section 7.9): at
//! a pixel sample on a surface whose light cluster links share among their members by normal
//! alone, the diffuse light is gathered again from the sample's own point, by cosine-distributed
//! rays that read the solved radiance of whatever they meet (the sky where they leave). The
//! first bounce of indirect light then follows the real geometry and occlusion at the point
//! (a fin's shadowed face lit by the next fin), while the hierarchy still carries every later
//! bounce; the sampled emitters' direct light is added at the point as everywhere else.
//!
//! Each ray is a term on the radiance the met patch sends a Lambertian receiver, so a gathered
//! pixel is re-lit by re-weighing like any other.

use glam::Vec3;

use super::lights::sky_terms;
use super::surface::{element_at, front_point, SurfacePoint};
use super::terms::Term;
use crate::geometry::light_query::cosine_direction;
use crate::geometry::Tracer;
use crate::rgb::Rgb;
use crate::sampling::Rng;
use crate::scene::Scene;
use crate::solver::{Hierarchy, Target};

/// The gathered diffuse light at sample `sp` (lifted to `xs`) on element `p` as terms: `side²`
/// rays stratified over the cosine-weighted hemisphere about the shading normal, each weighted
/// by `reflectance` over their count (a Lambertian surface reflects `ρ` times the mean radiance
/// of cosine-distributed directions). A ray below the geometric surface, or that meets the back
/// of a surface, brings nothing.
#[allow(clippy::too_many_arguments)]
pub(super) fn gather_terms(
    scene: &Scene,
    tracer: &Tracer,
    h: &Hierarchy,
    (sp, xs, p): (&SurfacePoint, Vec3, u32),
    reflectance: Rgb,
    side: u32,
    rng: &mut Rng,
    terms: &mut Vec<Term>,
) {
    let w = reflectance * (1.0 / (side * side) as f32);
    for k in 0..side * side {
        let d = cosine_direction(sp.shading, (k % side, k / side), side, rng);
        if sp.normal.dot(d) <= 0.0 {
            continue;
        }
        match tracer.intersect(xs, d, 0.0) {
            None => {
                let first = terms.len();
                sky_terms(scene, d, terms);
                for t in &mut terms[first..] {
                    t.w = t.w * w;
                }
            }
            Some(hit) if hit.front => {
                let q = front_point(scene, &hit);
                let e = element_at(scene, h, &q);
                // A glossy surface met sends the receiver what its interaction toward it holds.
                let node = if scene.material_of(&scene.polygons[q.input as usize]).is_glossy() {
                    h.find_node(e, Target::Patch(p)).unwrap_or(u32::MAX)
                } else {
                    u32::MAX
                };
                terms.push(Term::linked(e, node, w));
                let y = q.point + q.normal * tracer.epsilon();
                for (k, delta) in h.direct_correction(tracer, (q.input, e), (y, q.normal), rng) {
                    terms.push(Term::emission(h.direct.emitters[k], w * delta));
                }
            }
            Some(_) => {}
        }
    }
}
