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

/// Second words of library-internal streams.
///
/// The planner's streams have an action index as their second word; every other stream of
/// the library sets the top bit ([`INTERNAL`](crate::rng::domain::INTERNAL)) and puts a
/// 16-bit tag below it ([`tag`](crate::rng::domain::tag)), so the two never coincide. Core
/// declares its own tags here; each world declares its tags next to its code (the needle's
/// in `skillplan_sim::needle::streams`), conventionally two ASCII letters
/// (`tag(u16::from_be_bytes(*b"XY"))`), and keeps them distinct from the others.
pub mod domain {
    /// The top bit, set in the second word of every library-internal stream.
    pub const INTERNAL: u64 = 1 << 63;

    /// The second word of the library-internal streams tagged `code`.
    ///
    /// ```
    /// use skillplan_core::rng::domain::{INTERNAL, tag};
    /// assert_eq!(tag(u16::from_be_bytes(*b"AB")), INTERNAL + 0x4142);
    /// ```
    pub const fn tag(code: u16) -> u64 {
        INTERNAL | code as u64
    }

    /// Mixture initialisation (k-means++ seeding); third word: restart index.
    pub const GMM_INIT: u64 = tag(0);
    /// Mixture sampling.
    pub const GMM_SAMPLE: u64 = tag(1);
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

    #[test]
    fn core_tags_keep_their_values() {
        // Every seeded result depends on these: they must never change.
        assert_eq!(domain::GMM_INIT, 1 << 63);
        assert_eq!(domain::GMM_SAMPLE, (1 << 63) + 1);
    }
}
