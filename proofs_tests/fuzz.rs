//! Fuzzing that stays in the suite: generated scenario text and generated
//! inputs to the public API (non-finite values, huge and tiny magnitudes,
//! wrong sizes, degenerate polygons). Each case must end without a panic,
//! in a typed error with a message, or in a valid outcome (checked below
//! for each entry point). The always-on tests run a few hundred cases; the
//! `#[ignore]`d ones many thousands (`cargo test --release --test proofs
//! fuzz:: -- --ignored --nocapture`). Each prints its case count and a
//! tally of what the cases got.

use std::collections::BTreeMap;
use std::panic::{catch_unwind, AssertUnwindSafe};

use ccmpc::controller::StepInput;
use ccmpc::eq03_observer::LqeWeights;
use ccmpc::eq06_voronoi_cell::voronoi_partition;
use ccmpc::eq10_problem::ObjectivePoint;
use ccmpc::experiment::{run, Scenario};
use ccmpc::geometry::chebyshev::chebyshev_centre_fast;
use ccmpc::geometry::{chebyshev_centre, ConvexPolygon};
use ccmpc::nalgebra::{DMatrix, DVector};
use ccmpc::setup::PositionSetup;
use ccmpc::DeploymentAgent;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::common::geometry::random_region;

const PAPER_TOML: &str = include_str!("../scenarios/paper.toml");

/// What the cases of one fuzz test got, by kind, printed at the end.
#[derive(Default)]
struct Tally(BTreeMap<String, usize>);

impl Tally {
    fn add(&mut self, kind: impl Into<String>) {
        *self.0.entry(kind.into()).or_default() += 1;
    }

    fn print(&self, test: &str, cases: usize) {
        let parts: Vec<String> = self.0.iter().map(|(k, v)| format!("{v} {k}")).collect();
        println!("{test}: {cases} cases: {}", parts.join(", "));
    }
}

/// A value from a pool that mixes ordinary magnitudes with the ones that
/// break arithmetic.
fn value(rng: &mut ChaCha8Rng) -> f64 {
    match rng.random_range(0..14) {
        0 => f64::NAN,
        1 => f64::INFINITY,
        2 => f64::NEG_INFINITY,
        3 => 1e300,
        4 => -1e300,
        5 => 1e-300,
        6 => 1e200,
        7 => 0.0,
        8 => -1.0,
        9 => 1e-12,
        _ => rng.random_range(-20.0..20.0),
    }
}

/// Mostly an ordinary value of `range`; with probability `p_odd` one of
/// the pool's.
fn mostly(rng: &mut ChaCha8Rng, p_odd: f64, range: std::ops::Range<f64>) -> f64 {
    if rng.random_bool(p_odd) {
        value(rng)
    } else {
        rng.random_range(range)
    }
}

/// A generated TOML value for a scenario key: numbers from the pool,
/// wrong types, wrong lengths.
fn toml_value(rng: &mut ChaCha8Rng) -> String {
    let number = |rng: &mut ChaCha8Rng| {
        let v = value(rng);
        if v.is_nan() {
            "nan".to_owned()
        } else if v.is_infinite() {
            if v > 0.0 { "inf" } else { "-inf" }.to_owned()
        } else {
            format!("{v:?}")
        }
    };
    match rng.random_range(0..8) {
        0 => "\"text\"".to_owned(),
        1 => "true".to_owned(),
        2 => "[]".to_owned(),
        3 => format!("{}", rng.random_range(-3i64..1000)),
        4 => {
            let n = rng.random_range(1..6);
            let items: Vec<String> = (0..n).map(|_| number(rng)).collect();
            format!("[{}]", items.join(", "))
        }
        5 => format!("[[{}, {}]]", number(rng), number(rng)),
        _ => number(rng),
    }
}

/// The paper's scenario text, mutated one to three times: a value
/// replaced, a line dropped, an unknown key added, the text cut short, or
/// the whole file replaced by nothing or a comment.
fn scenario_text(rng: &mut ChaCha8Rng) -> String {
    let mut lines: Vec<String> = PAPER_TOML.lines().map(str::to_owned).collect();
    for _ in 0..rng.random_range(1..4) {
        let k = rng.random_range(0..lines.len().max(1));
        match rng.random_range(0..10) {
            0 => {
                lines.remove(k.min(lines.len().saturating_sub(1)));
            }
            1 => lines.insert(k, format!("unknown_key = {}", toml_value(rng))),
            2 => {
                let cut = rng.random_range(0..lines.len().max(1));
                lines.truncate(cut);
            }
            3 => return ["", "# only a comment", "\n\n"][rng.random_range(0..3)].to_owned(),
            4..=6 => {
                // Scale a number of a `key = value` line.
                let candidates: Vec<usize> = (0..lines.len())
                    .filter(|&i| lines[i].contains(" = ") && !lines[i].starts_with('#'))
                    .collect();
                if let Some(&i) = candidates.get(rng.random_range(0..candidates.len().max(1))) {
                    let f = [0.0, -1.0, 0.5, 2.0, 10.0, 1e-3][rng.random_range(0..6)];
                    lines[i] = scale_numbers(&lines[i], f);
                }
            }
            _ => {
                // Replace the value of a `key = value` line.
                let candidates: Vec<usize> = (0..lines.len())
                    .filter(|&i| lines[i].contains(" = ") && !lines[i].starts_with('#'))
                    .collect();
                if let Some(&i) = candidates.get(rng.random_range(0..candidates.len().max(1))) {
                    let key = lines[i].split(" = ").next().unwrap_or("").to_owned();
                    lines[i] = format!("{key} = {}", toml_value(rng));
                }
            }
        }
    }
    lines.join("\n")
}

/// The line with every number after ` = ` multiplied by `f`.
fn scale_numbers(line: &str, f: f64) -> String {
    let Some((key, rest)) = line.split_once(" = ") else {
        return line.to_owned();
    };
    let rest = rest.split('#').next().unwrap_or("");
    let mut out = String::new();
    let mut number = String::new();
    for ch in rest.chars().chain(std::iter::once(' ')) {
        if ch.is_ascii_digit() || ch == '.' || ch == '-' || ch == 'e' {
            number.push(ch);
        } else {
            if !number.is_empty() {
                match number.parse::<f64>() {
                    Ok(v) => out.push_str(&format!("{:?}", v * f)),
                    Err(_) => out.push_str(&number),
                }
                number.clear();
            }
            out.push(ch);
        }
    }
    format!("{key} = {}", out.trim_end())
}

/// One scenario case: parsed, validated, and if accepted run for at most
/// two control steps (fleets and rates kept small so the case is quick).
fn scenario_case(rng: &mut ChaCha8Rng, tally: &mut Tally) {
    let text = scenario_text(rng);
    let parsed = catch_unwind(|| Scenario::from_toml(&text));
    let Ok(parsed) = parsed else {
        panic!("Scenario::from_toml panicked on:\n{text}");
    };
    let mut s = match parsed {
        Ok(s) => s,
        Err(e) => {
            assert!(!e.to_string().is_empty());
            tally.add("refused");
            return;
        }
    };
    let ratio = s.timing.T_out / s.timing.T_in;
    // Dense QPs grow as N_p³: a horizon of hundreds is valid but slow.
    if s.agents.len() > 12 || !(1.0..=1000.0).contains(&ratio) || s.controller.N_p > 40 {
        tally.add("accepted, too long to run");
        return;
    }
    s.timing.duration = 2.0 * s.timing.T_out;
    let result = catch_unwind(AssertUnwindSafe(|| run(&s)));
    let Ok(result) = result else {
        panic!("experiment::run panicked on:\n{text}");
    };
    match result {
        Ok(r) => {
            assert_eq!(r.rows.len(), 2 * s.agents.len(), "{text}");
            assert!(r
                .rows
                .iter()
                .all(|row| row.centre.iter().all(|c| c.is_finite())));
            tally.add("ran");
        }
        Err(e) => {
            assert!(!e.to_string().is_empty());
            tally.add("stopped with an error");
        }
    }
}

/// A random convex polygon scaled to a diagonal of `10⁻⁴ … 10⁵` and
/// shifted, a rectangle of pool values, or up to seven pool vertices.
fn polygon(rng: &mut ChaCha8Rng) -> Result<ConvexPolygon, String> {
    let r = if rng.random_bool(0.5) {
        let m = rng.random_range(3..9);
        let p = random_region(rng, m);
        let size = 10f64.powf(rng.random_range(-4.0..5.0)) / p.scale();
        let shift = [mostly(rng, 0.1, -1e3..1e3), mostly(rng, 0.1, -1e3..1e3)];
        ConvexPolygon::from_vertices(
            p.vertices()
                .iter()
                .map(|v| [v[0] * size + shift[0], v[1] * size + shift[1]])
                .collect(),
        )
    } else if rng.random_bool(0.3) {
        let (a, b) = (value(rng), value(rng));
        ConvexPolygon::rectangle(a.min(b), a.max(b), -value(rng).abs(), value(rng).abs())
    } else {
        let n = rng.random_range(0..8);
        ConvexPolygon::from_vertices((0..n).map(|_| [value(rng), value(rng)]).collect())
    };
    r.map_err(|e| e.to_string())
}

/// One geometry case: polygon construction, containment, both Chebyshev
/// routes and the partition.
fn geometry_case(rng: &mut ChaCha8Rng, tally: &mut Tally) {
    let w = match polygon(rng) {
        Ok(w) => w,
        Err(msg) => {
            assert!(!msg.is_empty());
            tally.add("polygon refused");
            return;
        }
    };
    tally.add("polygon accepted");
    for _ in 0..4 {
        let p = [value(rng), value(rng)];
        let (inside, violation) = (w.contains(p, 0.0), w.violation(p));
        if p.iter().any(|x| !x.is_finite()) && (p[0].is_nan() || p[1].is_nan()) {
            assert!(!inside, "{p:?} contained in {:?}", w.vertices());
        }
        assert_eq!(inside, violation <= 0.0, "{p:?}: violation {violation}");
    }
    let (H, theta) = w.halfplanes();
    match (
        chebyshev_centre(&H, &theta),
        chebyshev_centre_fast(&H, &theta),
    ) {
        (Ok(a), Ok(b)) => {
            let tol = 1e-6 * w.scale();
            assert!((a.radius - b.radius).abs() <= tol, "{a:?} vs {b:?}");
            tally.add("centre by both routes");
        }
        (Err(_), Err(_)) => tally.add("centre refused by both routes"),
        (a, b) => panic!(
            "routes disagree on {:?}: LP {a:?}, fast {b:?}",
            w.vertices()
        ),
    }
    let n = rng.random_range(0..6);
    let positions: Vec<[f64; 2]> = (0..n)
        .map(|_| {
            if rng.random_bool(0.7) {
                let v = w.vertices()[rng.random_range(0..w.len())];
                let c = w.centroid();
                let t = rng.random_range(0.0..1.0);
                [c[0] + t * (v[0] - c[0]), c[1] + t * (v[1] - c[1])]
            } else {
                [value(rng), value(rng)]
            }
        })
        .collect();
    match voronoi_partition(&w, &positions) {
        Ok(p) => {
            // Coordinates carry rounding of |x| ε, so each cell's area is
            // off by about its perimeter times that: relative to area(W),
            // n · R ε / diagonal for a polygon at distance R (factor 100
            // for the clipping's several operations per vertex).
            let total: f64 = p.cells.iter().map(|c| c.area()).sum();
            let far = w
                .vertices()
                .iter()
                .flatten()
                .fold(0.0f64, |m, x| m.max(x.abs()));
            let rel = 1e-9 + 100.0 * n as f64 * f64::EPSILON * far / w.scale();
            assert!(
                (total - w.area()).abs() <= rel * w.area(),
                "{total} vs {} (relative tolerance {rel:e})",
                w.area()
            );
            tally.add("partition");
        }
        Err(e) => {
            assert!(!e.to_string().is_empty());
            tally.add("partition refused");
        }
    }
}

/// One controller case: the §4 agent's step with a generated estimate,
/// cell rows and disturbance mean (rows of wrong sizes included).
fn controller_case(rng: &mut ChaCha8Rng, agent: &DeploymentAgent, tally: &mut Tally) {
    let n_x = if rng.random_bool(0.9) {
        4
    } else {
        rng.random_range(0..6)
    };
    let x_hat = DVector::from_fn(n_x, |_, _| mostly(rng, 0.03, -5.0..5.0));
    let (H, theta) = if rng.random_bool(0.7) {
        // A cell about the estimate's neighbourhood, perhaps not holding it.
        let m = rng.random_range(3..9);
        let p = random_region(rng, m);
        let (H, t) = p.halfplanes();
        let (size, c) = (rng.random_range(0.1..20.0) / p.scale(), p.centroid());
        let shift = [rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0)];
        let theta = DVector::from_fn(t.len(), |j, _| {
            let (hx, hy) = (H[(j, 0)], H[(j, 1)]);
            let row = (t[j] - hx * c[0] - hy * c[1]) * size + hx * shift[0] + hy * shift[1];
            if rng.random_bool(0.02) {
                value(rng)
            } else {
                row
            }
        });
        (H, theta)
    } else {
        let s = rng.random_range(0..7);
        let cols = if rng.random_bool(0.95) { 2 } else { 3 };
        let H = DMatrix::from_fn(s, cols, |_, _| mostly(rng, 0.03, -1.0..1.0));
        (H, DVector::from_fn(s, |_, _| mostly(rng, 0.03, 0.0..10.0)))
    };
    let mu_d = DVector::from_fn(4, |_, _| mostly(rng, 0.03, -2.0..2.0));
    let mut ctrl = agent.controller().clone();
    let objective = ObjectivePoint {
        x0: DVector::from_vec(vec![1.0, 0.0, 2.0, 0.0]),
        u0: DVector::zeros(2),
    };
    let moments = agent.moments().clone();
    let input = StepInput {
        x_hat: &x_hat,
        H_W: &H,
        theta: &theta,
        objective: &objective,
        mu_d: &mu_d,
        moments_prev: &moments,
    };
    match catch_unwind(AssertUnwindSafe(|| ctrl.step(&input))) {
        Err(_) => panic!("Ccmpc::step panicked on x̂ {x_hat:?}, H {H:?}, θ {theta:?}, μ_d {mu_d:?}"),
        Ok(Ok(report)) => {
            if let Some(plan) = report.outcome.plan() {
                assert!(plan.U.iter().all(|u| u.is_finite()));
                // A plan is only ever made for a bounded cell.
                assert!(H.nrows() >= 3, "a plan for a cell of {} rows", H.nrows());
            }
            tally.add(format!("step {}", report.outcome.label()));
        }
        Ok(Err(e)) => {
            assert!(!e.to_string().is_empty());
            tally.add("step refused");
        }
    }
}

/// One set-up case: the §4 position subsystem from generated `T_s`, `g`,
/// weights and noise diagonals, and one step of Proposition 1's moments.
fn setup_case(rng: &mut ChaCha8Rng, tally: &mut Tally) {
    let diag = |rng: &mut ChaCha8Rng, n: usize| {
        let n = if rng.random_bool(0.9) {
            n
        } else {
            rng.random_range(0..6)
        };
        DVector::from_fn(n, |_, _| mostly(rng, 0.03, 1e-4..1.0))
    };
    let T_s = mostly(rng, 0.05, 1e-3..0.5);
    let g = mostly(rng, 0.05, 1.0..20.0);
    let weights = LqeWeights::paper_prediction();
    let (sd, sg) = (diag(rng, 4), diag(rng, 2));
    let setup = catch_unwind(|| PositionSetup::new(T_s, g, &weights, &sd, &sg))
        .unwrap_or_else(|_| panic!("PositionSetup::new panicked on T_s {T_s}, g {g}"));
    let setup = match setup {
        Ok(s) => s,
        Err(e) => {
            assert!(!e.to_string().is_empty());
            tally.add("set-up refused");
            return;
        }
    };
    tally.add("set-up accepted");
    let plant = &setup.plant;
    let Ok(m0) = plant.initial_moments() else {
        tally.add("initial moments refused");
        return;
    };
    let mu = DVector::from_fn(4, |_, _| mostly(rng, 0.1, -1.0..1.0));
    match plant.advance_moments(&m0, &mu) {
        Ok(m1) => {
            assert!(m1.Sigma_eps().iter().all(|v| v.is_finite()));
            assert!(m1.mu_eps().iter().all(|v| v.is_finite()), "μ_δ {mu:?}");
            tally.add("moments advanced");
        }
        Err(e) => {
            assert!(!e.to_string().is_empty());
            tally.add("moments refused");
        }
    }
}

fn fuzz(test: &str, cases: usize, seed: u64, mut case: impl FnMut(&mut ChaCha8Rng, &mut Tally)) {
    let mut tally = Tally::default();
    for k in 0..cases {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(k as u64);
        case(&mut rng, &mut tally);
    }
    tally.print(test, cases);
}

#[test]
fn fuzz_scenarios() {
    fuzz("fuzz_scenarios", 160, 11, scenario_case);
}

#[test]
fn fuzz_geometry() {
    fuzz("fuzz_geometry", 600, 12, geometry_case);
}

#[test]
fn fuzz_controller_steps() {
    let agent = DeploymentAgent::paper().unwrap();
    fuzz("fuzz_controller_steps", 300, 13, |rng, t| {
        controller_case(rng, &agent, t)
    });
}

#[test]
fn fuzz_setups() {
    fuzz("fuzz_setups", 300, 14, setup_case);
}

#[test]
#[ignore = "long: thousands of generated scenarios, each run for two control steps"]
fn fuzz_scenarios_long() {
    fuzz("fuzz_scenarios_long", 5_000, 21, scenario_case);
}

#[test]
#[ignore = "long: 100 000 generated polygons, points and partitions"]
fn fuzz_geometry_long() {
    fuzz("fuzz_geometry_long", 100_000, 22, geometry_case);
}

#[test]
#[ignore = "long: 20 000 generated controller steps and set-ups"]
fn fuzz_controller_and_setups_long() {
    let agent = DeploymentAgent::paper().unwrap();
    fuzz("fuzz_controller_long", 10_000, 23, |rng, t| {
        controller_case(rng, &agent, t)
    });
    fuzz("fuzz_setups_long", 10_000, 24, setup_case);
}
