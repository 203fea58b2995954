//! MCAP logs: messages written and read per second, and bytes per demonstration step, for
//! a needle trial (the first shared human trial of level 3, or the built-in demonstrator's
//! when the shared data is absent) and for an arm demonstration (the scripted workshop
//! demonstration of seed 7 as a recording of its spec, in the ROS 2 layout of
//! `record::ros`).
//!
//! `cargo bench --bench record`; criterion prints the rates as throughput (elements =
//! messages); the sizes are printed first. Writing goes to memory (a `Cursor`), so the
//! numbers are the encoder's, CDR plus zstd, not the disk's.

use std::hint::black_box;
use std::io::Cursor;
use std::path::PathBuf;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use skillplan::sim::arm::demo::{Task, recordings};
use skillplan::sim::needle::skills::builtin_demonstrations;
use skillplan::sim::needle::{Level, Trial};
use skillplan::sim::record::needle::{demo_from_log, write_trial};
use skillplan::sim::record::ros::{RosWriteOptions, read_recording, write_recording};
use skillplan::sim::record::{Log, LogWriter};

fn needle_demo() -> (String, Level, Trial) {
    let root = std::env::var_os("SKILLPLAN_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data"));
    let dir = root.join("needle-master/human-2015-10-19");
    if let Ok(rd) = std::fs::read_dir(&dir) {
        let mut trials: Vec<PathBuf> = rd
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| Trial::level_of(p) == Some(3))
            .collect();
        trials.sort();
        if let Some(p) = trials.first() {
            let level = Level::load(dir.join("environment_3.txt")).unwrap();
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            return (name, level, Trial::load(p).unwrap());
        }
    }
    println!("record bench: shared data absent; using a built-in demonstration");
    let mut d = builtin_demonstrations(3, 1, 5).unwrap();
    let (level, mut t) = d.remove(2);
    ("builtin".into(), level, t.remove(0))
}

fn write_needle(level: &Level, trial: &Trial) -> (Vec<u8>, u64) {
    let mut w = LogWriter::new(Cursor::new(Vec::new()), "<memory>").unwrap();
    write_trial(&mut w, level, trial, None).unwrap();
    let n = w.messages();
    (w.finish().unwrap().into_inner(), n)
}

fn needle(c: &mut Criterion) {
    let (name, level, trial) = needle_demo();
    let (bytes, n) = write_needle(&level, &trial);
    let steps = trial.rows.len();
    println!(
        "needle trial {name}: {steps} steps, {n} messages, {} bytes, {:.0} bytes/step",
        bytes.len(),
        bytes.len() as f64 / steps as f64
    );
    let mut g = c.benchmark_group("record_needle");
    g.throughput(Throughput::Elements(n));
    g.bench_function("write", |b| {
        b.iter(|| black_box(write_needle(black_box(&level), black_box(&trial))))
    });
    g.bench_function("read", |b| {
        b.iter(|| {
            let log = Log::from_bytes(black_box(&bytes), "<memory>").unwrap();
            black_box(demo_from_log(&log).unwrap())
        })
    });
    g.finish();
}

fn arm_bench(c: &mut Criterion) {
    let task = Task::Workshop;
    let model = task.model().unwrap();
    let rec = recordings(task, &model, 1, 7).unwrap().remove(0);
    let opts = RosWriteOptions::default();
    let write = || {
        let mut w = LogWriter::new(Cursor::new(Vec::new()), "<memory>").unwrap();
        write_recording(&mut w, &model, &rec, &opts).unwrap();
        let n = w.messages();
        (w.finish().unwrap().into_inner(), n)
    };
    let (bytes, n) = write();
    let steps = rec.len();
    println!(
        "arm demonstration (workshop, seed 7): {steps} steps, {n} messages, {} bytes, {:.0} bytes/step",
        bytes.len(),
        bytes.len() as f64 / steps as f64
    );
    // Read from a file, as users do (`read_recording` takes a path).
    let p = std::env::temp_dir().join(format!("skillplan-bench-{}.mcap", std::process::id()));
    std::fs::write(&p, &bytes).unwrap();
    let mut g = c.benchmark_group("record_arm");
    g.throughput(Throughput::Elements(n));
    g.sample_size(20);
    g.bench_function("write", |b| b.iter(|| black_box(write())));
    g.bench_function("read", |b| {
        b.iter(|| black_box(read_recording(&model, black_box(&p)).unwrap()))
    });
    g.finish();
    let _ = std::fs::remove_file(&p);
}

criterion_group!(benches, needle, arm_bench);
criterion_main!(benches);
