//! Fuzz target: `readers::mcap` (see `fuzz/readers.rs`).
#![no_main]

#[path = "../readers.rs"]
mod readers;

libfuzzer_sys::fuzz_target!(init: readers::panics_are_caught_by_the_reader(), |data: &[u8]| {
    readers::unless_a_panic_escapes(|| readers::mcap(data));
});
