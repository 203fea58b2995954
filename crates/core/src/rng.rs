//! Counter-based random streams.
//!
//! Every random draw of the library comes from a stream named by four integers
//! `(seed, a, b, c)`; for the planner these are `(seed, action, iteration, sample)`.
//! The four words are the 256-bit ChaCha key itself, so distinct names give independent
//! streams and no stream depends on the order in which threads ask for them: a parallel
//! run gives the same bits as a serial one.
//!
//! ```
//! use rand::Rng;
//! let mut a = skillplan_core::rng::stream(7, 0, 3, 12);
//! let mut b = skillplan_core::rng::stream(7, 0, 3, 12);
//! assert_eq!(a.random::<u64>(), b.random::<u64>());
//! ```

use rand::SeedableRng;
pub use rand_chacha::ChaCha8Rng as StreamRng;

/// Domain tags for the second word of a stream, so that library-internal streams never
/// coincide with planner streams (whose second word is an action index).
pub mod domain {
    /// Mixture initialisation (k-means++ seeding); third word: restart index.
    pub const GMM_INIT: u64 = 1 << 63;
    /// Mixture sampling.
    pub const GMM_SAMPLE: u64 = (1 << 63) + 1;
    /// Needle Master random levels; third word: attempt index.
    pub const NEEDLE_LEVEL: u64 = (1 << 63) + 0x4e4c;
    /// Needle Master scripted demonstrator.
    pub const NEEDLE_DEMO: u64 = (1 << 63) + 0x4e44;
}

/// The random stream named `(seed, a, b, c)`.
pub fn stream(seed: u64, a: u64, b: u64, c: u64) -> StreamRng {
    let mut key = [0u8; 32];
    for (i, w) in [seed, a, b, c].into_iter().enumerate() {
        key[8 * i..8 * i + 8].copy_from_slice(&w.to_le_bytes());
    }
    StreamRng::from_seed(key)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn streams_differ_by_every_word() {
        let base: u64 = stream(1, 2, 3, 4).random();
        for s in [
            stream(0, 2, 3, 4),
            stream(1, 0, 3, 4),
            stream(1, 2, 0, 4),
            stream(1, 2, 3, 0),
        ] {
            let mut s = s;
            assert_ne!(base, s.random::<u64>());
        }
        assert_eq!(base, stream(1, 2, 3, 4).random::<u64>());
    }
}
