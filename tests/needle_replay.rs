//! Replay of the shared real Needle Master trials.

mod common;

use skillplan::sim::needle::replay::replay;
use skillplan::sim::needle::{Level, Trial, World};

#[test]
fn every_human_trial_replays_step_by_step_within_a_thousandth_of_a_pixel() {
    let Some(dir) = common::needle_data() else {
        return;
    };
    let mut trials: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "csv"))
        .collect();
    trials.sort();
    assert_eq!(trials.len(), 40);
    for path in &trials {
        let l = Trial::level_of(path).unwrap();
        let world = World::new(Level::load(dir.join(format!("environment_{l}.txt"))).unwrap());
        let trial = Trial::load(path).unwrap();
        let r = replay(&world, &trial);
        println!(
            "{} steps {} dev {:.2e} drift {:.2e} {:?}",
            path.file_name().unwrap().to_string_lossy(),
            r.steps,
            r.max_deviation_px,
            r.max_drift_px,
            r.outcome
        );
        assert!(
            r.max_deviation_px < 1e-3,
            "{}: {}",
            path.display(),
            r.max_deviation_px
        );
    }
}
