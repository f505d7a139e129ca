//! Values of patch pairs that the triple refinement asks for again and again.
//!
//! The triples through a reflector `j` are refined toward each receiving input in turn, and
//! each time the recursion splits the same sources and the same reflector the same way: in the
//! Cornell box with a glossy floor a pair's visibility was estimated 5 times over and its form
//! factor 8 times. Each value is a deterministic function of the two patches' names (their
//! sample points are seeded by them), so keeping it changes no result, only the time.

use std::collections::HashMap;
use std::hash::BuildHasher;

use foldhash::fast::FixedState;
use parking_lot::Mutex;

use crate::geometry::PatchKey;

/// Which value of a pair.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub(super) enum PairValue {
    /// `visibility(a, b)` of two inputs, with the first estimate's ray count.
    RootVisibility,
    /// `visibility(a, b)` with the refinement's ray count.
    Visibility,
    /// The visible fraction from `b` to the exposed part of `a`.
    ExposedVisibility,
    /// `patch_form_factor(a, b)`'s mean.
    FormFactor,
    /// The lobe mean's denominator for reflector `a` and receiver `b`, the same for every source.
    LobeProjection,
}

type Key = (PairValue, PatchKey, PatchKey);

/// Shards, so that the refinement's threads seldom wait on one another.
const SHARDS: usize = 16;

/// Bytes an entry takes in a shard's table, its share of the empty slots included.
pub(super) const ENTRY_BYTES: usize = 64;

/// A bounded, shared table of pair values. Once `capacity` entries are held, new values are
/// computed and returned but not kept: memory stays within what the job was admitted with.
pub(super) struct PairMemo {
    shards: Box<[Mutex<HashMap<Key, f32, FixedState>>]>,
    /// Picks a key's shard: seeded apart from the tables' own hasher, whose top bits they use
    /// to tell entries apart (all keys of a shard would share them).
    shard_hasher: FixedState,
    capacity_per_shard: usize,
}

impl PairMemo {
    pub(super) fn new(capacity: usize) -> PairMemo {
        PairMemo {
            shards: (0..SHARDS).map(|_| Mutex::new(HashMap::with_hasher(FixedState::default()))).collect(),
            shard_hasher: FixedState::with_seed(0x5AAD),
            capacity_per_shard: capacity / SHARDS,
        }
    }

    /// The value `what` of `(a, b)`, from the table or from `compute` (called outside the lock:
    /// two threads may both compute a missing value, and they get the same).
    pub(super) fn get_or(
        &self,
        what: PairValue,
        a: PatchKey,
        b: PatchKey,
        compute: impl FnOnce() -> f32,
    ) -> f32 {
        let key = (what, a, b);
        let shard = &self.shards[self.shard_hasher.hash_one(key) as usize % SHARDS];
        if let Some(&v) = shard.lock().get(&key) {
            return v;
        }
        let v = compute();
        let mut table = shard.lock();
        if table.len() < self.capacity_per_shard {
            table.insert(key, v);
        }
        v
    }

    /// Entries held.
    #[cfg(test)]
    fn len(&self) -> usize {
        self.shards.iter().map(|s| s.lock().len()).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(input: u32, path: u64) -> PatchKey {
        PatchKey { input, depth: 1, path }
    }

    #[test]
    fn a_kept_value_is_returned_without_computing_it_again_and_the_table_stays_bounded() {
        let memo = PairMemo::new(4 * SHARDS);
        let mut calls = 0;
        let mut get = |what, a, b, v| {
            memo.get_or(what, a, b, || {
                calls += 1;
                v
            })
        };
        assert_eq!(get(PairValue::Visibility, key(0, 1), key(1, 2), 0.25), 0.25);
        assert_eq!(get(PairValue::Visibility, key(0, 1), key(1, 2), 0.75), 0.25);
        // The order of the pair and the kind of value are part of the name.
        assert_eq!(get(PairValue::Visibility, key(1, 2), key(0, 1), 0.5), 0.5);
        assert_eq!(get(PairValue::FormFactor, key(0, 1), key(1, 2), 0.125), 0.125);
        assert_eq!(calls, 3);
        for n in 0..10_000 {
            memo.get_or(PairValue::FormFactor, key(2, n), key(3, n), || 1.0);
        }
        assert!(memo.len() <= 4 * SHARDS, "{} entries held", memo.len());
    }
}
