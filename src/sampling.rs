//! Deterministic random numbers for jittered sampling.
//!
//! Every random stream is seeded from *what* is being sampled (a patch pair, a pixel), never
//! from a thread or a global counter, so results do not depend on the thread count or the
//! order of work.

/// SplitMix64 finaliser: a strong 64-bit mixing function.
pub fn mix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The salts that keep each random stream of a render apart: every stream is
/// `hash_words(&[seed, SALT, names...])` (some put the salt after the names), so two streams that
/// draw for the same patches still draw independently. Each value is used in one place only.
pub mod salt {
    /// A pixel's eye samples, shadow rays and final gather (`render::view`).
    pub const PIXEL: u64 = 0x1AA6E;
    /// The points and shadow rays of the mean irradiance every light gives a patch.
    pub const PATCH_LIGHTS: u64 = 0x6469_7265_6374;
    /// The points and shadow rays of the emitters' mean irradiance over an element.
    pub const AREA_IRRADIANCE: u64 = 0x6172_6561;
    /// A glossy interaction's direct light of the punctual lights and sky.
    pub const GLOSSY_DIRECT: u64 = 0x676c_6f73_7379;
    /// The direct light each input polygon reflects, as refinement weighs it (no seed).
    pub const INPUT_DIRECT: u64 = 0x0069_6e70_7574;
    /// An element's ray links (`solver::ray_links`).
    pub const RAY_LINKS: u64 = 0x7261_796c;
    /// The points on the reflector of a lobe mean, shared by every source of the pair.
    pub const LOBE_POINTS: u64 = 0x10BE;
    /// The directions of a lobe mean, the whole triple's own.
    pub const LOBE_DIRECTIONS: u64 = 0x10BF;
    /// The rays of a near link between cluster ends.
    pub const NEAR_LINK: u64 = 0x4EA2;
    /// The spread of the sky's light over a patch.
    pub const SKY_SPREAD: u64 = 0x736b_7973_706c;
    /// The visibility of a link with a cluster end.
    pub const END_VISIBILITY: u64 = 0xC1;
    /// Which points of a patch are exposed, and the visibility from them (after the names).
    pub const EXPOSURE: u64 = 0xE4905ED;
    /// The visibility between a patch and the eye (after the names).
    pub const EYE_VISIBILITY: u64 = 0xE7E;
    /// The eye paths that weigh refinement by view importance.
    pub const IMPORTANCE: u64 = 0x1A907;

    /// Every salt, for the test that they differ.
    pub const ALL: [u64; 14] = [
        PIXEL,
        PATCH_LIGHTS,
        AREA_IRRADIANCE,
        GLOSSY_DIRECT,
        INPUT_DIRECT,
        RAY_LINKS,
        LOBE_POINTS,
        LOBE_DIRECTIONS,
        NEAR_LINK,
        SKY_SPREAD,
        END_VISIBILITY,
        EXPOSURE,
        EYE_VISIBILITY,
        IMPORTANCE,
    ];
}

/// Hash several words into one seed.
pub fn hash_words(words: &[u64]) -> u64 {
    words.iter().fold(0x243F_6A88_85A3_08D3, |h, &w| mix64(h ^ w))
}

/// A small PCG-XSH-RR 32-bit generator (O'Neill 2014).
#[derive(Clone, Debug)]
pub struct Rng {
    state: u64,
    inc: u64,
}

impl Rng {
    /// A generator whose stream is a pure function of `seed`.
    pub fn new(seed: u64) -> Rng {
        let mut r = Rng { state: 0, inc: (mix64(seed ^ 0xDA3E_39CB_94B9_5BDB) << 1) | 1 };
        r.next_u32();
        r.state = r.state.wrapping_add(mix64(seed));
        r.next_u32();
        r
    }

    /// The next 32 random bits.
    pub fn next_u32(&mut self) -> u32 {
        let old = self.state;
        self.state = old.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(self.inc);
        let xorshifted = (((old >> 18) ^ old) >> 27) as u32;
        let rot = (old >> 59) as u32;
        xorshifted.rotate_right(rot)
    }

    /// A uniform float in [0, 1).
    pub fn next_f32(&mut self) -> f32 {
        (self.next_u32() >> 8) as f32 * (1.0 / (1u32 << 24) as f32)
    }

    /// A uniform integer in `0..n` (`n` at least 1), by Lemire's multiply and shift (the
    /// bias, under `n / 2^32`, is far below any sample count here).
    pub fn below(&mut self, n: u32) -> u32 {
        ((u64::from(self.next_u32()) * u64::from(n.max(1))) >> 32) as u32
    }

    /// Put `items` in a uniformly random order (Fisher-Yates, one draw an item after the first).
    pub fn shuffle<T>(&mut self, items: &mut [T]) {
        for s in 1..items.len() {
            items.swap(s, self.below(s as u32 + 1) as usize);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_stream_has_a_salt_of_its_own() {
        let mut salts = salt::ALL.to_vec();
        salts.sort_unstable();
        salts.dedup();
        assert_eq!(salts.len(), salt::ALL.len(), "two streams share a salt");
    }

    #[test]
    fn streams_are_reproducible_and_uniform() {
        let mut a = Rng::new(7);
        let mut b = Rng::new(7);
        let xs: Vec<f32> = (0..10_000).map(|_| a.next_f32()).collect();
        let ys: Vec<f32> = (0..10_000).map(|_| b.next_f32()).collect();
        assert_eq!(xs, ys);
        let mean = xs.iter().sum::<f32>() / xs.len() as f32;
        // 10^4 uniforms: the mean's standard deviation is 0.0029; allow 5 sigma.
        assert!((mean - 0.5).abs() < 0.015, "mean {mean}");
        assert!(xs.iter().all(|x| (0.0..1.0).contains(x)));
    }

    #[test]
    fn shuffles_are_permutations_with_every_order_about_as_likely() {
        let mut rng = Rng::new(3);
        let mut counts = [0u32; 6];
        let orders = [[0, 1, 2], [0, 2, 1], [1, 0, 2], [1, 2, 0], [2, 0, 1], [2, 1, 0]];
        for _ in 0..60_000 {
            let mut v = [0u32, 1, 2];
            rng.shuffle(&mut v);
            let k = orders.iter().position(|o| *o == v).expect("a permutation of 0, 1, 2");
            counts[k] += 1;
        }
        // 10^4 expected each, standard deviation 91: allow 5 of them.
        assert!(counts.iter().all(|&c| c.abs_diff(10_000) < 460), "{counts:?}");
    }
}
