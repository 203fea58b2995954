//! The second words of the Needle Master's random streams, all in one place.
//!
//! Every random draw of the game comes from `rng::stream(seed, STREAM, k, j)` with one of
//! these as `STREAM`: library-internal tags ([`skillplan_core::rng::domain::tag`]), distinct
//! from core's own tags, from the arm's and from each other. Their values name every seeded
//! level, demonstration and plan: they must never change.

use skillplan_core::rng::domain::tag;

/// The random level generator (`rng::stream(seed, LEVEL_STREAM, attempt, 0)` and
/// `rng::stream(seed, LEVEL_STREAM, k, 1)`); tag `"NL"`.
pub const LEVEL_STREAM: u64 = tag(u16::from_be_bytes(*b"NL"));

/// The scripted demonstrator (`rng::stream(seed, DEMO_STREAM, 0, 0)`); tag `"ND"`.
pub const DEMO_STREAM: u64 = tag(u16::from_be_bytes(*b"ND"));

/// The choice of the built-in training levels
/// (`rng::stream(seed, TRAINING_STREAM, level, 0)`): [`LEVEL_STREAM`] + `0x100`.
pub const TRAINING_STREAM: u64 = LEVEL_STREAM + 0x100;

/// The seeds of the planner's retries (`rng::stream(plan_seed, RETRY_STREAM, attempt, 0)`):
/// [`LEVEL_STREAM`] + `0x200`.
pub const RETRY_STREAM: u64 = LEVEL_STREAM + 0x200;

/// The seeds of a plan's later laps, when a gate was still missed after its retries
/// (`rng::stream(attempt_seed, LAP_STREAM, lap, 0)`): [`LEVEL_STREAM`] + `0x400`.
pub const LAP_STREAM: u64 = LEVEL_STREAM + 0x400;

/// The harder random levels with tissue (`rng::stream(seed, TISSUE_LEVEL_STREAM, attempt,
/// 0)`): [`LEVEL_STREAM`] + `0x300`.
pub const TISSUE_LEVEL_STREAM: u64 = LEVEL_STREAM + 0x300;

#[cfg(test)]
mod tests {
    use super::*;
    use skillplan_core::rng::domain::{GMM_INIT, GMM_SAMPLE};

    #[test]
    fn stream_words_keep_their_values() {
        // The values these had when they lived in `skillplan_core::rng::domain`.
        assert_eq!(LEVEL_STREAM, (1 << 63) + 0x4e4c);
        assert_eq!(DEMO_STREAM, (1 << 63) + 0x4e44);
        assert_eq!(TRAINING_STREAM, (1 << 63) + 0x4e4c + 0x100);
        assert_eq!(RETRY_STREAM, (1 << 63) + 0x4e4c + 0x200);
        assert_eq!(TISSUE_LEVEL_STREAM, (1 << 63) + 0x4e4c + 0x300);
        assert_eq!(LAP_STREAM, (1 << 63) + 0x4e4c + 0x400);
    }

    #[test]
    fn stream_words_are_distinct() {
        let all = [
            GMM_INIT,
            GMM_SAMPLE,
            LEVEL_STREAM,
            DEMO_STREAM,
            TRAINING_STREAM,
            RETRY_STREAM,
            TISSUE_LEVEL_STREAM,
            LAP_STREAM,
        ];
        for (i, a) in all.iter().enumerate() {
            for b in &all[i + 1..] {
                assert_ne!(a, b);
            }
        }
    }
}
