//! The cross-entropy planner on analytic problems with known optima.

mod common;

use common::gaussian_skill;
use nalgebra::{DMatrix, DVector};
use skillplan::core::Error;
use skillplan::core::cem::{
    CemConfig, CemResult, Objective, Problem, Rejection, Surrogate, Weighting, optimize,
};
use skillplan::core::gmm::GaussianMixture;
use skillplan::core::skill::SkillLibrary;
use skillplan::core::skill::{SkillModel, Standardizer};
use skillplan::core::task::{ActionProblem, ChainConfig, run_chain};

/// A point `xi` in the plane; its one feature vector is the point. A disc is forbidden.
struct Disc {
    centre: [f64; 2],
    radius: f64,
}

impl Disc {
    fn inside(&self, p: &[f64]) -> bool {
        (p[0] - self.centre[0]).hypot(p[1] - self.centre[1]) < self.radius
    }
}

impl Problem for Disc {
    type Rollout = [f64; 2];
    fn dim(&self) -> usize {
        2
    }
    fn rollout(&self, xi: &[f64]) -> Result<[f64; 2], Rejection> {
        if self.inside(xi) {
            return Err(Rejection::new("obstacle"));
        }
        Ok([xi[0], xi[1]])
    }
    fn step_features(&self, r: &[f64; 2], out: &mut Vec<f64>) {
        out.extend(r);
    }
}

fn start() -> Surrogate {
    Surrogate::gaussian(DVector::zeros(2), DMatrix::identity(2, 2)).unwrap()
}

const OBSTACLE: Disc = Disc {
    centre: [1.5, 0.5],
    radius: 0.8,
};

#[test]
fn converges_to_the_known_optimum_past_an_obstacle() {
    let skill = gaussian_skill("reach", &[3.0, 1.0], 0.5);
    let cfg = CemConfig {
        n_iter: 20,
        record_samples: true,
        ..CemConfig::default()
    };
    let res = optimize(&OBSTACLE, &Objective::new(&skill), start(), &cfg).unwrap();
    // The expert density peaks at (3, 1), outside the disc.
    assert!(
        (res.best[0] - 3.0).abs() < 0.05 && (res.best[1] - 1.0).abs() < 0.05,
        "{:?}",
        res.best
    );
    assert!(
        (res.mean[0] - 3.0).abs() < 0.05 && (res.mean[1] - 1.0).abs() < 0.05,
        "{:?}",
        res.mean
    );
    // Cost J = -mean log N(x; target, 0.25 I) = ln(2 pi 0.25) + E|x - target|^2 / 0.5: it
    // falls toward the floor ln(2 pi 0.25) = 0.45 as the samples' spread shrinks, never
    // below it by more than sampling noise.
    let costs = res.costs();
    assert!(costs[0] > costs[costs.len() - 1] + 1.0);
    let floor = (2.0 * std::f64::consts::PI * 0.25).ln();
    let last = costs[costs.len() - 1];
    assert!(last > floor - 0.02 && last < floor + 0.15, "{costs:?}");
    // The start overlaps the disc: samples were rejected, never accepted inside it.
    assert!(res.rejected["obstacle"] > 0);
    let mut seen = 0;
    for t in &res.trace {
        for s in t.samples.as_ref().unwrap() {
            assert_eq!(s.log_weight.is_some(), !OBSTACLE.inside(&s.xi));
            assert_eq!(
                s.rejection.as_deref() == Some("obstacle"),
                OBSTACLE.inside(&s.xi)
            );
            seen += 1;
        }
        assert_eq!(t.accepted, 100);
        assert_eq!(
            t.samples.as_ref().unwrap().len(),
            100 + t.rejected.values().sum::<usize>()
        );
    }
    assert!(seen >= 2000);
}

#[test]
fn sum_of_likelihoods_and_elites_also_converge() {
    let skill = gaussian_skill("reach", &[3.0, 1.0], 0.5);
    for cfg in [
        CemConfig {
            n_iter: 20,
            weighting: Weighting::SumLikelihood,
            ..CemConfig::default()
        },
        CemConfig {
            n_iter: 20,
            elite_fraction: Some(0.2),
            ..CemConfig::default()
        },
    ] {
        let res = optimize(&OBSTACLE, &Objective::new(&skill), start(), &cfg).unwrap();
        assert!(
            (res.best[0] - 3.0).abs() < 0.1 && (res.best[1] - 1.0).abs() < 0.1,
            "{cfg:?}: {:?}",
            res.best
        );
    }
}

#[test]
fn all_infeasible_ends_with_a_typed_error_inside_the_budget() {
    let wall = Disc {
        centre: [0.0, 0.0],
        radius: 1e9,
    };
    let skill = gaussian_skill("reach", &[3.0, 1.0], 0.5);
    let cfg = CemConfig {
        max_rejections: 500,
        ..CemConfig::default()
    };
    match optimize(&wall, &Objective::new(&skill), start(), &cfg) {
        Err(Error::Infeasible {
            accepted,
            budget,
            rejected,
            iteration,
            ..
        }) => {
            assert_eq!((accepted, budget, iteration), (0, 500, 0));
            assert_eq!(rejected["obstacle"], 500);
        }
        other => panic!("expected Infeasible, got {other:?}"),
    }
}

#[test]
fn bit_identical_on_one_and_two_threads() {
    let skill = gaussian_skill("reach", &[3.0, 1.0], 0.5);
    let run = |threads| -> CemResult {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                let cfg = CemConfig {
                    n_iter: 8,
                    seed: 11,
                    record_samples: true,
                    ..CemConfig::default()
                };
                optimize(&OBSTACLE, &Objective::new(&skill), start(), &cfg).unwrap()
            })
    };
    let (a, b) = (run(1), run(2));
    assert_eq!(a, b);
    let bits = |r: &CemResult| {
        r.trace
            .iter()
            .flat_map(|t| t.mean.clone())
            .map(f64::to_bits)
            .collect::<Vec<_>>()
    };
    assert_eq!(bits(&a), bits(&b));
    // And another seed gives another plan.
    let cfg = CemConfig {
        n_iter: 8,
        seed: 12,
        ..CemConfig::default()
    };
    let c = optimize(&OBSTACLE, &Objective::new(&skill), start(), &cfg).unwrap();
    assert_ne!(a.best, c.best);
}

#[test]
fn mixture_surrogate_keeps_two_modes() {
    // The expert is bimodal, at (-2, 0) and (2, 0); a 2-component surrogate finds both.
    let expert = GaussianMixture::new(
        vec![0.5, 0.5],
        vec![
            DVector::from_vec(vec![-2.0, 0.0]),
            DVector::from_vec(vec![2.0, 0.0]),
        ],
        vec![DMatrix::identity(2, 2) * 0.1; 2],
    )
    .unwrap();
    let skill = SkillModel::new(
        "two",
        vec!["x".into(), "y".into()],
        Standardizer {
            mean: vec![0.0; 2],
            scale: vec![1.0; 2],
        },
        expert,
    )
    .unwrap();
    let init = GaussianMixture::new(
        vec![0.5, 0.5],
        vec![
            DVector::from_vec(vec![-0.5, 0.5]),
            DVector::from_vec(vec![0.5, -0.5]),
        ],
        vec![DMatrix::identity(2, 2) * 2.0; 2],
    )
    .unwrap();
    let free = Disc {
        centre: [100.0, 100.0],
        radius: 1.0,
    };
    let cfg = CemConfig {
        n_iter: 15,
        n_samples: 200,
        ..CemConfig::default()
    };
    let res = optimize(
        &free,
        &Objective::new(&skill),
        Surrogate::Mixture(init),
        &cfg,
    )
    .unwrap();
    let Surrogate::Mixture(g) = &res.surrogate else {
        panic!()
    };
    let mut xs: Vec<f64> = g.means().iter().map(|m| m[0]).collect();
    xs.sort_by(f64::total_cmp);
    assert!(
        (xs[0] + 2.0).abs() < 0.3 && (xs[1] - 2.0).abs() < 0.3,
        "{:?}",
        g.means()
    );
}

#[test]
fn bad_configuration_and_dimensions_are_errors() {
    let skill = gaussian_skill("reach", &[3.0, 1.0], 0.5);
    let obj = Objective::new(&skill);
    let e = optimize(
        &OBSTACLE,
        &obj,
        start(),
        &CemConfig {
            alpha: 0.0,
            ..CemConfig::default()
        },
    )
    .unwrap_err();
    assert!(e.to_string().contains("alpha"), "{e}");
    let three = Surrogate::gaussian(DVector::zeros(3), DMatrix::identity(3, 3)).unwrap();
    assert!(matches!(
        optimize(&OBSTACLE, &obj, three, &CemConfig::default()),
        Err(Error::Dimension { .. })
    ));
    let wrong = gaussian_skill("reach", &[3.0, 1.0, 0.0], 0.5);
    let e = optimize(
        &OBSTACLE,
        &Objective::new(&wrong),
        start(),
        &CemConfig::default(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("not a positive multiple"), "{e}");
    assert!(Surrogate::gaussian(DVector::zeros(2), DMatrix::zeros(2, 2)).is_err());
}

/// Moves a point from the state to `xi`. The action's features are the displacement; the
/// goal features (and the next action's) are the absolute end position.
struct Move {
    from: [f64; 2],
}

impl Problem for Move {
    type Rollout = [f64; 2];
    fn dim(&self) -> usize {
        2
    }
    fn rollout(&self, xi: &[f64]) -> Result<[f64; 2], Rejection> {
        Ok([xi[0], xi[1]])
    }
    fn step_features(&self, r: &[f64; 2], out: &mut Vec<f64>) {
        out.extend([r[0] - self.from[0], r[1] - self.from[1]]);
    }
    fn goal_features(&self, r: &[f64; 2], out: &mut Vec<f64>) {
        out.extend(r);
    }
}

impl ActionProblem for Move {
    type State = [f64; 2];
    fn initial_surrogate(&self) -> Surrogate {
        Surrogate::gaussian(
            DVector::from_column_slice(&self.from),
            DMatrix::identity(2, 2),
        )
        .unwrap()
    }
    fn end_state(&self, r: &[f64; 2]) -> [f64; 2] {
        *r
    }
}

#[test]
fn the_goal_term_moves_where_a_two_action_chain_ends() {
    let mut lib = SkillLibrary::new();
    // SHIFT: displacement ~ N((2, 0), I). PLACE: position ~ N((2, 1.5), 0.1^2 I).
    lib.insert(gaussian_skill("SHIFT", &[2.0, 0.0], 1.0))
        .unwrap();
    lib.insert(gaussian_skill("PLACE", &[2.0, 1.5], 0.1))
        .unwrap();
    let end_of_shift = |beta: f64| {
        let cfg = ChainConfig {
            cem: CemConfig {
                n_iter: 20,
                n_samples: 200,
                beta,
                seed: 5,
                ..CemConfig::default()
            },
            ..ChainConfig::default()
        };
        let res = run_chain(
            &lib,
            &["SHIFT", "PLACE"],
            None,
            [0.0, 0.0],
            &cfg,
            |_, _, _, s: &[f64; 2]| Ok(Move { from: *s }),
        )
        .unwrap();
        assert!(res.completed());
        assert_eq!(res.actions[0].goal.as_deref(), Some("PLACE"));
        assert_eq!(res.actions[1].goal, None);
        // The second action starts where the first ended.
        assert_eq!(
            res.actions[0].end_state,
            [res.actions[0].xi[0], res.actions[0].xi[1]]
        );
        res.actions[0].end_state
    };
    // Without the goal the shift ends at its own mode (2, 0). With it, the log-weight
    // -|d - (2,0)|^2 / 2 - |p - (2,1.5)|^2 / (2 0.01) peaks at y = 1.5 * 100 / 101.
    let free = end_of_shift(0.0);
    let full = end_of_shift(1.0);
    assert!(
        (free[0] - 2.0).abs() < 0.1 && free[1].abs() < 0.1,
        "{free:?}"
    );
    assert!(
        (full[0] - 2.0).abs() < 0.03 && (full[1] - 150.0 / 101.0).abs() < 0.03,
        "{full:?}"
    );
}

#[test]
fn a_chain_with_a_missing_skill_fails_before_planning() {
    let mut lib = SkillLibrary::new();
    lib.insert(gaussian_skill("SHIFT", &[2.0, 0.0], 1.0))
        .unwrap();
    let mut called = false;
    let e = run_chain(
        &lib,
        &["SHIFT", "PLACE"],
        None,
        [0.0, 0.0],
        &ChainConfig::default(),
        |_, _, _, s: &[f64; 2]| {
            called = true;
            Ok(Move { from: *s })
        },
    )
    .unwrap_err();
    assert!(!called);
    assert!(
        e.to_string().contains("PLACE") && e.to_string().contains("SHIFT"),
        "{e}"
    );
}

#[test]
fn an_infeasible_action_is_an_honest_failure_of_the_chain() {
    struct Blocked;
    impl Problem for Blocked {
        type Rollout = ();
        fn dim(&self) -> usize {
            2
        }
        fn rollout(&self, _: &[f64]) -> Result<(), Rejection> {
            Err(Rejection::new("collision"))
        }
        fn step_features(&self, _: &(), _: &mut Vec<f64>) {}
    }
    impl ActionProblem for Blocked {
        type State = ();
        fn initial_surrogate(&self) -> Surrogate {
            start()
        }
        fn end_state(&self, _: &()) {}
    }
    let mut lib = SkillLibrary::new();
    lib.insert(gaussian_skill("A", &[0.0, 0.0], 1.0)).unwrap();
    let cfg = ChainConfig {
        cem: CemConfig {
            max_rejections: 50,
            ..CemConfig::default()
        },
        ..ChainConfig::default()
    };
    let res = run_chain(&lib, &["A", "A"], None, (), &cfg, |_, _, _, _| Ok(Blocked)).unwrap();
    let f = res.failure.unwrap();
    assert_eq!((f.index, f.action.as_str()), (0, "A"));
    assert!(f.error.to_string().contains("collision: 50"), "{}", f.error);
    assert!(res.actions.is_empty());
}

/// `Move` behind a wall: with `blocked` every sample is rejected.
struct Walled {
    inner: Move,
    blocked: bool,
}

impl Problem for Walled {
    type Rollout = [f64; 2];
    fn dim(&self) -> usize {
        2
    }
    fn rollout(&self, xi: &[f64]) -> Result<[f64; 2], Rejection> {
        if self.blocked {
            return Err(Rejection::new("wall"));
        }
        self.inner.rollout(xi)
    }
    fn step_features(&self, r: &[f64; 2], out: &mut Vec<f64>) {
        self.inner.step_features(r, out)
    }
    fn goal_features(&self, r: &[f64; 2], out: &mut Vec<f64>) {
        self.inner.goal_features(r, out)
    }
}

impl ActionProblem for Walled {
    type State = [f64; 2];
    fn initial_surrogate(&self) -> Surrogate {
        self.inner.initial_surrogate()
    }
    fn end_state(&self, r: &[f64; 2]) -> [f64; 2] {
        *r
    }
}

#[test]
fn a_chain_driver_falls_back_retries_observes_and_stops() {
    use skillplan::core::task::{Attempt, ChainDriver, Verdict, run_chain_with};
    /// Action 0: blocked in its first formulation, sent back once, then continued from an
    /// "observed" state 10 to the right of the planned end. Action 1: stopped.
    struct Driver {
        asked: Vec<(usize, usize, usize)>,
        plans: Vec<Vec<f64>>,
        observed: Option<[f64; 2]>,
    }
    impl ChainDriver for Driver {
        type Problem = Walled;
        fn problem(
            &mut self,
            at: Attempt<'_>,
            state: &[f64; 2],
        ) -> skillplan::core::Result<Option<Walled>> {
            self.asked.push((at.index, at.retry, at.fallback));
            if at.fallback > 1 {
                return Ok(None);
            }
            Ok(Some(Walled {
                inner: Move { from: *state },
                blocked: at.index == 0 && at.fallback == 0,
            }))
        }
        fn executed(
            &mut self,
            at: Attempt<'_>,
            _: &Walled,
            rollout: &[f64; 2],
            planned_end: [f64; 2],
        ) -> skillplan::core::Result<Verdict<[f64; 2]>> {
            self.plans.push(rollout.to_vec());
            Ok(match (at.index, at.retry) {
                (0, 0) => Verdict::Retry,
                (0, _) => {
                    let seen = [planned_end[0] + 10.0, planned_end[1]];
                    self.observed = Some(seen);
                    Verdict::Continue(seen)
                }
                _ => Verdict::Stop("the block fell off".into()),
            })
        }
    }
    let mut lib = SkillLibrary::new();
    lib.insert(gaussian_skill("SHIFT", &[2.0, 0.0], 1.0))
        .unwrap();
    lib.insert(gaussian_skill("PLACE", &[2.0, 1.5], 0.1))
        .unwrap();
    let cfg = ChainConfig {
        cem: CemConfig {
            n_iter: 5,
            n_samples: 50,
            max_rejections: 200,
            seed: 9,
            ..CemConfig::default()
        },
        ..ChainConfig::default()
    };
    let run = |driver: &mut Driver| {
        run_chain_with(&lib, &["SHIFT", "PLACE"], None, [0.0, 0.0], &cfg, driver).unwrap()
    };
    let mut d = Driver {
        asked: Vec::new(),
        plans: Vec::new(),
        observed: None,
    };
    let res = run(&mut d);
    // Action 0: fallback 0 infeasible, fallback 1 planned, sent back; the retry again
    // through both formulations; action 1 once.
    assert_eq!(
        d.asked,
        vec![(0, 0, 0), (0, 0, 1), (0, 1, 0), (0, 1, 1), (1, 0, 0)]
    );
    assert_eq!(res.actions.len(), 2);
    assert_eq!(res.actions[0].attempt, (1, 1));
    // The retry drew on other streams than the first plan.
    assert_ne!(d.plans[0], d.plans[1]);
    // The chain went on from the driver's state, not the planned end.
    assert_eq!(Some(res.actions[0].end_state), d.observed);
    assert_eq!(res.actions[0].end_state[0], res.actions[0].xi[0] + 10.0);
    // Action 1 started there: its displacement from the observed state is PLACE's mode.
    let p1 = &res.actions[1].xi;
    let from = d.observed.unwrap();
    let moved = [p1[0] - from[0] - 2.0, p1[1] - from[1] - 1.5];
    assert!(moved[0].hypot(moved[1]) < 0.3, "{p1:?} from {from:?}");
    let f = res.failure.expect("stopped");
    assert_eq!(f.index, 1);
    match f.error {
        Error::Unfinished { action, reason } => {
            assert_eq!(action, "PLACE");
            assert_eq!(reason, "the block fell off");
        }
        e => panic!("{e}"),
    }
    // Deterministic: the same run again gives the same plans.
    let mut again = Driver {
        asked: Vec::new(),
        plans: Vec::new(),
        observed: None,
    };
    run(&mut again);
    assert_eq!(d.plans, again.plans);
}

#[test]
fn a_chain_driver_backtracks_to_the_action_before() {
    use skillplan::core::task::{Attempt, ChainDriver, Verdict, run_chain_with};
    /// Action 1 is sent back twice as `Backtrack` (once after its plan, once as an
    /// infeasible problem), then continued; action 0 is re-planned each time.
    struct Driver {
        asked: Vec<(usize, usize)>,
        starts: Vec<[f64; 2]>,
    }
    impl ChainDriver for Driver {
        type Problem = Walled;
        fn problem(
            &mut self,
            at: Attempt<'_>,
            state: &[f64; 2],
        ) -> skillplan::core::Result<Option<Walled>> {
            if at.fallback > 0 {
                return Ok(None);
            }
            self.asked.push((at.index, at.retry));
            if at.index == 1 {
                self.starts.push(*state);
            }
            Ok(Some(Walled {
                inner: Move { from: *state },
                // Action 1's second try cannot be planned.
                blocked: at.index == 1 && at.retry == 1,
            }))
        }
        fn executed(
            &mut self,
            at: Attempt<'_>,
            _: &Walled,
            _: &[f64; 2],
            planned_end: [f64; 2],
        ) -> skillplan::core::Result<Verdict<[f64; 2]>> {
            Ok(if at.index == 1 && at.retry == 0 {
                Verdict::Backtrack
            } else {
                Verdict::Continue(planned_end)
            })
        }
        fn backtrack_infeasible(&mut self, at: Attempt<'_>, _: &skillplan::core::Error) -> bool {
            at.retry < 2
        }
    }
    let mut lib = SkillLibrary::new();
    lib.insert(gaussian_skill("SHIFT", &[2.0, 0.0], 1.0))
        .unwrap();
    lib.insert(gaussian_skill("PLACE", &[2.0, 1.5], 0.1))
        .unwrap();
    let cfg = ChainConfig {
        cem: CemConfig {
            n_iter: 5,
            n_samples: 50,
            max_rejections: 200,
            seed: 9,
            ..CemConfig::default()
        },
        ..ChainConfig::default()
    };
    let mut d = Driver {
        asked: Vec::new(),
        starts: Vec::new(),
    };
    let res = run_chain_with(&lib, &["SHIFT", "PLACE"], None, [0.0, 0.0], &cfg, &mut d).unwrap();
    // Each send-back re-plans action 0 on its next retry, then action 1 on its next.
    assert_eq!(
        d.asked,
        vec![(0, 0), (1, 0), (0, 1), (1, 1), (0, 2), (1, 2)]
    );
    assert!(res.failure.is_none());
    assert_eq!(res.actions.len(), 2);
    assert_eq!(res.actions[0].attempt.0, 2);
    assert_eq!(res.actions[1].attempt.0, 2);
    // Action 1 always started where that plan of action 0 ended: three different places.
    assert_eq!(d.starts.len(), 3);
    assert_ne!(d.starts[0], d.starts[1]);
    assert_ne!(d.starts[1], d.starts[2]);
    assert_eq!(d.starts[2], res.actions[0].end_state);
}

/// A point in the plane that "achieves" its action where `achieves` says so.
struct Marked {
    achieves: fn(&[f64; 2]) -> bool,
}

impl Problem for Marked {
    type Rollout = [f64; 2];
    fn dim(&self) -> usize {
        2
    }
    fn rollout(&self, xi: &[f64]) -> Result<[f64; 2], Rejection> {
        Ok([xi[0], xi[1]])
    }
    fn step_features(&self, r: &[f64; 2], out: &mut Vec<f64>) {
        out.extend(r);
    }
    fn achieves(&self, r: &[f64; 2]) -> bool {
        (self.achieves)(r)
    }
}

#[test]
fn the_best_sample_is_the_likeliest_that_achieves_the_action_and_the_update_does_not_see_it() {
    // The expert peaks at (3, 1); only the left half plane achieves the action.
    let skill = gaussian_skill("reach", &[3.0, 1.0], 0.5);
    let cfg = CemConfig {
        n_iter: 6,
        record_samples: true,
        ..CemConfig::default()
    };
    let run = |achieves: fn(&[f64; 2]) -> bool| {
        optimize(&Marked { achieves }, &Objective::new(&skill), start(), &cfg).unwrap()
    };
    let left = run(|p| p[0] < 0.0);
    let all = run(|_| true);
    let none = run(|_| false);
    // The same draws and updates whatever the rollouts achieve.
    for res in [&left, &none] {
        for (a, b) in res.trace.iter().zip(&all.trace) {
            assert_eq!(a.mean, b.mean);
            assert_eq!(a.best_log_weight, b.best_log_weight);
        }
    }
    // The likeliest of the recorded samples in the left half plane (the first of equals).
    let samples: Vec<(Vec<f64>, f64)> = left
        .trace
        .iter()
        .flat_map(|t| t.samples.as_ref().unwrap())
        .map(|s| (s.xi.clone(), s.log_weight.unwrap()))
        .collect();
    let likeliest = |keep: &dyn Fn(&[f64]) -> bool| {
        samples
            .iter()
            .filter(|(x, _)| keep(x))
            .fold(None::<&(Vec<f64>, f64)>, |b, s| match b {
                Some(b) if b.1 >= s.1 => Some(b),
                _ => Some(s),
            })
            .unwrap()
    };
    let (x, lw) = likeliest(&|x| x[0] < 0.0);
    assert!(x[0] < 0.0 && left.best_score.achieves);
    assert_eq!((&left.best, left.best_log_weight), (x, *lw));
    // Without the preference, the likeliest of all, well inside the right half.
    let (x, lw) = likeliest(&|_| true);
    assert!(x[0] > 1.0 && *lw > left.best_log_weight);
    assert_eq!((&all.best, all.best_log_weight), (x, *lw));
    assert!(all.best_score.achieves);
    // When no sample achieves it, the likeliest of all, said not to.
    assert_eq!(none.best, all.best);
    assert!(!none.best_score.achieves);
}

/// Batches stop short of the expected `M`-th acceptance, so few rollouts are wasted past
/// it (here 2% of them; batches of the whole expected count waste 10%): a half plane is forbidden and the surrogate walks away from it, so the acceptance
/// rate changes from iteration to iteration (about a half at the start, nearly one at the
/// end). Every rollout is counted; the samples taken are the accepted and rejected ones
/// of the trace.
#[test]
fn batches_roll_out_few_samples_past_the_last_one_taken() {
    use std::sync::atomic::{AtomicUsize, Ordering};
    struct HalfPlane(AtomicUsize);
    impl Problem for HalfPlane {
        type Rollout = [f64; 2];
        fn dim(&self) -> usize {
            2
        }
        fn rollout(&self, xi: &[f64]) -> Result<[f64; 2], Rejection> {
            self.0.fetch_add(1, Ordering::Relaxed);
            if xi[0] < 0.0 {
                return Err(Rejection::new("wall"));
            }
            Ok([xi[0], xi[1]])
        }
        fn step_features(&self, r: &[f64; 2], out: &mut Vec<f64>) {
            out.extend(r);
        }
    }
    let skill = gaussian_skill("reach", &[2.0, 0.0], 0.5);
    let cfg = CemConfig {
        n_iter: 10,
        ..CemConfig::default()
    };
    let problem = HalfPlane(AtomicUsize::new(0));
    let res = optimize(&problem, &Objective::new(&skill), start(), &cfg).unwrap();
    let taken: usize = res
        .trace
        .iter()
        .map(|t| t.accepted + t.rejected.values().sum::<usize>())
        .sum();
    let rolled = problem.0.load(Ordering::Relaxed);
    let first = &res.trace[0];
    let rate0 = first.accepted as f64 / (first.accepted + first.rejected["wall"]) as f64;
    assert!((0.35..0.65).contains(&rate0), "first acceptance {rate0}");
    assert!(
        rolled >= taken && (rolled as f64) < 1.05 * taken as f64,
        "{rolled} rolled, {taken} taken"
    );
    assert!(res.best[0] > 1.5, "{:?}", res.best);
}
