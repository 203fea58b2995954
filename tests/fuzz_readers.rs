//! The fuzz targets' readers on the stable toolchain, so that `cargo test` alone catches a
//! regression: every regression file under `tests/data/fuzz/<target>/` (inputs the fuzzer
//! once crashed on) and a fixed set of mutations of valid files of every format (byte
//! flips, digit changes, inserted `nan`/`inf`/huge numbers, huge length fields, cuts,
//! repeated chunks) are read without a panic, an abort or an allocation over 1 GiB, and a
//! refused input's error names the input.
//!
//! The long coverage-guided runs are `cargo fuzz` (see the README and `fuzz/`).

mod common;
#[path = "../fuzz/readers.rs"]
mod readers;
#[path = "../fuzz/seeds.rs"]
mod seeds;

use std::alloc::{GlobalAlloc, Layout, System};
use std::path::Path;

use rand::{Rng, RngCore};
use skillplan::core::rng;

/// The allocation no input may ask for: a declared size trusted.
const ALLOCATION_LIMIT: usize = 1 << 30;

/// The system allocator, refusing (with a message, then an abort) any single allocation
/// over [`ALLOCATION_LIMIT`], so that a trusted size fails the test at once rather than
/// succeeding on a machine with the memory.
struct Bounded;

unsafe impl GlobalAlloc for Bounded {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if layout.size() > ALLOCATION_LIMIT {
            too_large(layout.size());
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if layout.size() > ALLOCATION_LIMIT {
            too_large(layout.size());
        }
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if new_size > ALLOCATION_LIMIT {
            too_large(new_size);
        }
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

fn too_large(size: usize) -> ! {
    // No allocation here: the message is written from a stack buffer.
    use std::io::Write;
    let mut buf = [0u8; 96];
    let mut cur = std::io::Cursor::new(&mut buf[..]);
    let _ = writeln!(cur, "an input asked for {size} bytes at once");
    let n = cur.position() as usize;
    let _ = std::io::stderr().write_all(&buf[..n]);
    std::process::abort()
}

#[global_allocator]
static ALLOCATOR: Bounded = Bounded;

/// Mutations of each seed.
const MUTATIONS_PER_FORMAT: usize = 400;

/// One mutation of `data`, drawn from `r`.
fn mutate(data: &[u8], r: &mut impl Rng) -> Vec<u8> {
    let mut b = data.to_vec();
    let rounds = 1 + r.random_range(0..3);
    for _ in 0..rounds {
        if b.is_empty() {
            b.push(r.random());
            continue;
        }
        let at = r.random_range(0..b.len());
        match r.random_range(0..8) {
            0 => b[at] ^= 1 << r.random_range(0..8),
            1 => {
                // A digit changed (where there is one near).
                if let Some(p) = (at..b.len()).take(64).find(|&i| b[i].is_ascii_digit()) {
                    b[p] = b'0' + r.random_range(0..10u8);
                }
            }
            2 => {
                let s: &[u8] = [
                    &b"nan"[..],
                    b"inf",
                    b"-inf",
                    b"1e308",
                    b"-1e999",
                    b"99999999999999999999",
                    b"-0",
                    b"NaN",
                ][r.random_range(0..8)];
                b.splice(at..at, s.iter().copied());
            }
            3 => {
                // A number replaced by a huge one (a declared length, in a binary file).
                let v: u64 = [u64::MAX, 1 << 40, u32::MAX as u64, 1 << 31][r.random_range(0..4)];
                let end = (at + 8).min(b.len());
                b[at..end].copy_from_slice(&v.to_le_bytes()[..end - at]);
            }
            4 => b.truncate(at),
            5 => {
                let len = r.random_range(1..=64.min(b.len() - at));
                let chunk = b[at..at + len].to_vec();
                let times = r.random_range(1..4);
                for _ in 0..times {
                    b.splice(at..at, chunk.iter().copied());
                }
            }
            6 => {
                let len = r.random_range(1..=16.min(b.len() - at));
                b.drain(at..at + len);
            }
            _ => b[at] = r.random(),
        }
    }
    b
}

fn run(target: &str, data: &[u8]) -> Result<(), String> {
    match target {
        "level" => readers::level(data),
        "trial_csv" => readers::trial_csv(data),
        "urdf" => readers::urdf(data),
        "mcap" => readers::mcap(data),
        "skill_json" => readers::skill_json(data),
        "gmm_json" => readers::gmm_json(data),
        "task_spec" => readers::task_spec(data),
        other => panic!("no reader '{other}'"),
    }
}

/// Mutations of every seed of `target`: none panics; each seed is accepted; a refused
/// mutation's error is one line or more of text naming the input.
fn fuzz_format(target: &str, index: u64) {
    let data = common::needle_data();
    let seeds = seeds::seeds(target, data.as_deref());
    assert!(!seeds.is_empty(), "{target}: no seeds");
    for (name, s) in &seeds {
        run(target, s).unwrap_or_else(|e| panic!("{target} seed {name} is refused: {e}"));
    }
    let mut r = rng::stream(14, 0xF022, index, 0);
    let (mut accepted, mut refused) = (0, 0);
    for i in 0..MUTATIONS_PER_FORMAT {
        let (name, s) = &seeds[r.next_u32() as usize % seeds.len()];
        let m = mutate(s, &mut r);
        let got = std::panic::catch_unwind(|| run(target, &m));
        match got {
            Ok(Ok(())) => accepted += 1,
            Ok(Err(e)) => {
                refused += 1;
                assert!(
                    e.contains(readers::ORIGIN) || e.contains("<string>"),
                    "{target} mutation {i} of {name}: the error does not name the input: {e}"
                );
            }
            Err(_) => {
                let dir = std::env::temp_dir().join("skillplan-fuzz-findings");
                std::fs::create_dir_all(&dir).unwrap();
                let path = dir.join(format!("{target}-{i}"));
                std::fs::write(&path, &m).unwrap();
                panic!(
                    "{target} mutation {i} of {name} panicked; the input is {}",
                    path.display()
                );
            }
        }
    }
    eprintln!("{target}: {accepted} mutations accepted, {refused} refused with an error");
}

/// The regression files of `target` read without a panic.
fn regressions(target: &str) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/fuzz")
        .join(target);
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return;
    };
    for e in entries {
        let path = e.unwrap().path();
        let data = std::fs::read(&path).unwrap();
        let got = std::panic::catch_unwind(|| run(target, &data));
        assert!(got.is_ok(), "{} panics again", path.display());
    }
}

#[test]
fn level_files_survive_mutation() {
    regressions("level");
    fuzz_format("level", 0);
}

#[test]
fn trial_files_survive_mutation() {
    regressions("trial_csv");
    fuzz_format("trial_csv", 1);
}

#[test]
fn urdf_files_and_meshes_survive_mutation() {
    regressions("urdf");
    fuzz_format("urdf", 2);
}

#[test]
fn mcap_logs_survive_mutation() {
    regressions("mcap");
    fuzz_format("mcap", 3);
}

#[test]
fn skill_libraries_survive_mutation() {
    regressions("skill_json");
    fuzz_format("skill_json", 4);
}

#[test]
fn gaussian_mixtures_survive_mutation() {
    regressions("gmm_json");
    fuzz_format("gmm_json", 5);
}

#[test]
fn task_specs_survive_mutation() {
    regressions("task_spec");
    fuzz_format("task_spec", 6);
}
