//! The shipped task specs, compiled ([`TaskModel`]), say what the library's hand-written
//! assembly and workshop code says: on every step of seeded scripted demonstrations the
//! spec's predicates equal the hand-coded ones, the spec's segmentation rules give the same
//! segments, and the spec's feature maps give the same feature rows (to 1e-12), for both
//! tasks. This is the check that lets the per-task code go: the data carries the task.

use nalgebra::Isometry3;
use skillplan::sim::arm::execute::Gripper;
use skillplan::sim::arm::skills::{
    DemoConfig, Demonstration, PREDICATES, Replica, Task, demonstrations, segment, segment_features,
};
use skillplan::sim::arm::spec::TaskSpec;
use skillplan::sim::arm::world::{TaskModel, View};

struct Step {
    jaw: Vec<f64>,
    held: Option<(usize, Isometry3<f64>)>,
    mates: Vec<(usize, usize)>,
}

/// The world state a demonstration step records, as a spec view needs it: the jaw from
/// `q`, object 0 held (with its pose in the end frame) when the step says so, the link and
/// the node mated when it says so.
fn state(d: &Demonstration, replica: &Replica, i: usize) -> Step {
    let s = &d.steps[i];
    Step {
        jaw: vec![s.q[replica.jaw_index()]],
        held: s
            .predicates
            .grasped
            .then(|| (0, s.ee.inverse() * s.objects[0])),
        mates: if s.predicates.mated {
            vec![(0, 1)]
        } else {
            vec![]
        },
    }
}

fn view<'a>(d: &'a Demonstration, st: &'a Step, i: usize) -> View<'a> {
    let s = &d.steps[i];
    View {
        ee: &s.ee,
        gripper: s.gripper,
        jaw: &st.jaw,
        objects: &s.objects,
        held: st.held,
        mates: &st.mates,
    }
}

#[test]
fn spec_predicates_segments_and_features_equal_the_hand_coded_task() {
    for task in [Task::Assembly, Task::Workshop] {
        let model = TaskModel::new(TaskSpec::builtin(task.name()).unwrap()).unwrap();
        let robot = task.robot().unwrap();
        let replica = Replica::new(task, &robot).unwrap();
        let demos = demonstrations(task, &robot, 3, 21, &DemoConfig::default()).unwrap();
        let names = model.predicate_names();
        let mut steps = 0;
        let mut switches = vec![0usize; PREDICATES.len()];
        for (k, d) in demos.iter().enumerate() {
            let states: Vec<Step> = (0..d.steps.len()).map(|i| state(d, &replica, i)).collect();
            let mut rows = Vec::new();
            for i in 0..d.steps.len() {
                let values = model.predicates(&view(d, &states[i], i));
                let coded = d.steps[i].predicates.values();
                for (p, name) in PREDICATES.iter().enumerate() {
                    if let Some(j) = names.iter().position(|n| n == name) {
                        assert_eq!(
                            values[j], coded[p],
                            "{task:?} demo {k} step {i}: predicate {name} (jaw {:?}, q {:?})",
                            states[i].jaw, d.steps[i].q
                        );
                        if i > 0 && coded[p] != d.steps[i - 1].predicates.values()[p] {
                            switches[p] += 1;
                        }
                    } else {
                        // The workshop spec does without predicates that never hold there.
                        assert!(!coded[p], "{task:?}: {name} holds but the spec lacks it");
                    }
                }
                rows.extend(values);
                steps += 1;
            }
            let ours = model.segment(&rows, 3).unwrap();
            let coded = segment(d, 3).unwrap();
            assert_eq!(ours.len(), coded.len(), "{task:?} demo {k}");
            for ((label, start, end), c) in ours.iter().zip(&coded) {
                assert_eq!(
                    (label.as_str(), *start, *end),
                    (c.skill.name(), c.start, c.end),
                    "{task:?} demo {k}"
                );
                let skill = model.skill(label).unwrap();
                let mut f = Vec::new();
                let t0 = d.steps[*start].time;
                for i in *start..*end {
                    let s = &d.steps[i];
                    let prev = &d.steps[i.saturating_sub(1)];
                    let dt = s.time - prev.time;
                    let speed = if dt > 0.0 {
                        (s.ee.translation.vector - prev.ee.translation.vector).norm() / dt
                    } else {
                        0.0
                    };
                    model.step_features(skill, s.time - t0, speed, &view(d, &states[i], i), &mut f);
                }
                let want = segment_features(d, c);
                assert_eq!(f.len(), want.len(), "{task:?} demo {k} {label}");
                for (n, (a, b)) in f.iter().zip(&want).enumerate() {
                    assert!(
                        (a - b).abs() < 1e-12,
                        "{task:?} demo {k} {label} value {n} (column {}): {a} vs {b}",
                        n % skill.features.len()
                    );
                }
            }
        }
        // The comparison saw the predicates change, not only constant values.
        assert!(steps > 1000, "{task:?}: {steps} steps");
        for (p, name) in PREDICATES.iter().enumerate() {
            if names.iter().any(|n| n == name) {
                assert!(
                    switches[p] >= demos.len(),
                    "{task:?}: {name} switched {} times",
                    switches[p]
                );
            }
        }
        let _ = Gripper::Open;
    }
}
