//! Any bytes given to the importer load to a scene the solver can take, or fail with a one-line
//! error; never a panic (libFuzzer reports one as a crash), a hang or a huge allocation.
#![no_main]

use libfuzzer_sys::fuzz_target;
use trirad::brdf::max_glossy_albedo;
use trirad::scene::load_slice;

fuzz_target!(|data: &[u8]| {
    match load_slice(data) {
        Ok(scene) => {
            for p in &scene.polygons {
                assert!(p.corners().iter().all(|c| c.is_finite()), "non-finite vertex");
                assert!(p.emission.is_finite() && p.emission.min_channel() >= 0.0, "bad emission");
                assert!((p.material.0 as usize) < scene.materials.len(), "missing material");
            }
            for m in &scene.materials {
                let glossy =
                    if m.is_glossy() { max_glossy_albedo(m.exponent.max(1.0), m.theta_bound) } else { 0.0 };
                let total = m.diffuse.max_channel() + m.specular.max_channel() * glossy;
                assert!(
                    m.diffuse.min_channel() >= 0.0 && m.specular.min_channel() >= 0.0,
                    "negative reflectance"
                );
                assert!(total <= 1.0 + 1e-4, "material reflects {total}");
            }
            let c = &scene.camera;
            assert!(c.position.is_finite() && c.forward.is_finite(), "camera not finite");
            assert!(c.yfov > 0.0 && c.yfov < std::f32::consts::PI, "field of view {}", c.yfov);
        }
        Err(e) => {
            let msg = e.to_string();
            assert!(
                !msg.is_empty() && !msg.contains('\n') && msg.len() <= 400,
                "error not one line: {msg:?}"
            );
        }
    }
});
