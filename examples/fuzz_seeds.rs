//! Writes the seed corpus of every fuzz target: `cargo run --example fuzz_seeds -- DIR`
//! makes `DIR/<target>/<name>` for each target of `fuzz/` (valid files of its format, from
//! `fuzz/seeds.rs`; the shared Needle Master data is read from `$SKILLPLAN_DATA`, default
//! `../shared/data`, when it is there).

#[path = "../fuzz/seeds.rs"]
mod seeds;

use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = PathBuf::from(
        std::env::args()
            .nth(1)
            .ok_or("usage: fuzz_seeds DIR (the corpus folder)")?,
    );
    let root = std::env::var_os("SKILLPLAN_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data"));
    let data = root.join("needle-master/human-2015-10-19");
    let data = data.is_dir().then_some(data);
    for target in seeds::TARGETS {
        let dir = out.join(target);
        std::fs::create_dir_all(&dir)?;
        let seeds = seeds::seeds(target, data.as_deref());
        for (name, bytes) in &seeds {
            std::fs::write(dir.join(name), bytes)?;
        }
        println!("{target}: {} seeds in {}", seeds.len(), dir.display());
    }
    Ok(())
}
