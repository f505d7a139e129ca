//! The final gather (Lischinski, Smits and Greenberg 1994; Christensen 1995, section 7.9): at
//! a pixel sample on a surface whose light cluster links share among their members by normal
//! alone, the diffuse light is gathered again from the sample's own point, by cosine-distributed
//! rays that read the solved radiance of whatever they meet (the sky where they leave). The
//! first bounce of indirect light then follows the real geometry and occlusion at the point
//! (a fin's shadowed face lit by the next fin), while the hierarchy still carries every later
//! bounce; the sampled emitters' direct light is added at the point as everywhere else.
//!
//! A ray that meets a surface nearer than the size of the element there reads the element's
//! indirect light at the point by bouncing once more (as Jensen's photon-map final gather does
//! for short rays): an element's one value cannot say how its light varies as seen from close
//! by, where the grooves of a finned engine or the corner of a room are seen.
//!
//! Each ray is a term on the radiance the met patch sends a Lambertian receiver (or on its
//! indirect light), so a gathered pixel is re-lit by re-weighing like any other.

use glam::Vec3;

use super::lights::sky_terms;
use super::surface::{element_at, front_point, Shading, SurfacePoint};
use super::terms::Term;
use crate::geometry::light_query::cosine_direction;
use crate::rgb::Rgb;
use crate::sampling::Rng;
use crate::solver::Target;

/// A met element is read at its own value only where the ray came from at least this many times
/// its size (`√area`) away: nearer, the element's one value stands for light that varies across
/// it as seen from the ray's origin (the far and the near half of a fin seen from the next
/// fin), and the gather bounces once more from the point met. Larger is slower and nearer a
/// path tracer.
const NEAR_SIZES: f32 = 1.0;

impl Shading<'_> {
    /// The gathered diffuse light at sample `sp` (lifted to `xs`) on element `p` as terms:
    /// `side²` rays stratified over the cosine-weighted hemisphere about the shading normal, each
    /// weighted by `reflectance` over their count (a Lambertian surface reflects `ρ` times the
    /// mean radiance of cosine-distributed directions), each bouncing on through near hits up to
    /// `bounces` times. A ray below the geometric surface, or that meets the back of a surface,
    /// brings nothing.
    pub(super) fn gather_terms(
        &self,
        (sp, xs, p): (&SurfacePoint, Vec3, u32),
        reflectance: Rgb,
        (side, bounces): (u32, u32),
        rng: &mut Rng,
        terms: &mut Vec<Term>,
    ) {
        let w = reflectance * (1.0 / (side * side) as f32);
        for k in 0..side * side {
            let d = cosine_direction(sp.shading, (k % side, k / side), side, rng);
            if sp.normal.dot(d) <= 0.0 {
                continue;
            }
            self.gather_ray((xs, d, p), w, bounces, rng, terms);
        }
    }

    /// The terms of one gather ray from `origin` along `d` for receiving element `p`, weighted
    /// by `w`: the radiance of what it meets toward `p`, with the sampled emitters' light at the
    /// point met; where the point is near (see [`NEAR_SIZES`]) and Lambertian, its element's
    /// indirect light is replaced by one more cosine-distributed ray from there, up to `bounces`
    /// times.
    fn gather_ray(
        &self,
        (origin, d, p): (Vec3, Vec3, u32),
        w: Rgb,
        bounces: u32,
        rng: &mut Rng,
        terms: &mut Vec<Term>,
    ) {
        let Shading { scene, tracer, h } = *self;
        match tracer.intersect(origin, d, 0.0) {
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
                let glossy = scene.material_of(&scene.polygons[q.input as usize]).is_glossy();
                // A glossy surface met sends the receiver what its interaction toward it holds.
                let node =
                    if glossy { h.find_node(e, Target::Patch(p)).unwrap_or(u32::MAX) } else { u32::MAX };
                terms.push(Term::linked(e, node, w));
                let y = q.point + q.normal * tracer.epsilon();
                for (k, delta) in h.direct_correction(tracer, (q.input, e), (y, q.normal, q.shading), rng) {
                    terms.push(Term::emission(h.direct.emitters[k], w * delta));
                }
                let near = hit.t * hit.t < NEAR_SIZES * NEAR_SIZES * h.patches[e as usize].geom.area;
                if bounces == 0 || !near || glossy {
                    return;
                }
                let rho = h.rho_d[q.input as usize] * h.tint(e)[0];
                if !rho.is_black() {
                    let d = cosine_direction(q.shading, (0, 0), 1, rng);
                    terms.push(Term::indirect(e, w * -1.0));
                    if q.normal.dot(d) > 0.0 {
                        self.gather_ray((y, d, e), w * rho, bounces - 1, rng, terms);
                    }
                }
            }
            Some(_) => {}
        }
    }
}
