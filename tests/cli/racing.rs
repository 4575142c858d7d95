//! Racing over scenarios and the final re-ranking (`[search.racing]`, `[search.rerank]`):
//! the same rows on any thread count, fewer episodes than the unraced search, a best that the
//! re-ranking chose, intervals in best.json, and the inputs refused.

use std::path::Path;

use crate::{ehatune, num};

fn tmp(name: &str) -> crate::TempDir {
    crate::TempDir::new(&format!("racing-{name}"))
}

/// The main job, small: 16 scenarios, re-ranked on 32 (its design raced in stages of 8 and
/// 16, and experiments/racing.toml raced in stages of 4 and 16: [`STAGES`]).
const SMALL: [&str; 12] = [
    "--set",
    "scenarios.count=16",
    "--set",
    "search.rerank.scenarios=32",
    "--set",
    "search.candidates=128",
    "--set",
    "search.iterations=40",
    "--set",
    "search.starts=2",
    "--set",
    "duration_s=3.0",
];

const STAGES: [&str; 2] = ["--set", "search.racing.stages=[4, 16]"];

fn tune(exp: &str, dir: &Path, threads: &str, extra: &[&str]) {
    let mut args = vec![
        "tune",
        exp,
        "--quiet",
        "--threads",
        threads,
        "--out",
        dir.to_str().expect("utf8"),
    ];
    args.extend(SMALL);
    if exp.contains("racing") {
        args.extend(STAGES);
    }
    args.extend(extra);
    let out = ehatune(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn read(dir: &Path, f: &str) -> String {
    std::fs::read_to_string(dir.join(f)).expect("read")
}

fn json(dir: &Path, f: &str) -> serde_json::Value {
    serde_json::from_str(&read(dir, f)).expect("JSON")
}

#[test]
fn a_raced_tune_is_the_same_on_one_and_two_threads_and_spends_fewer_episodes() {
    let (a, b, full) = (tmp("t1"), tmp("t2"), tmp("full"));
    tune("experiments/racing.toml", &a, "1", &[]);
    tune("experiments/racing.toml", &b, "2", &[]);
    for f in ["evaluations.csv", "best.json", "history.csv"] {
        assert_eq!(read(&a, f), read(&b, f), "{f}");
    }
    // the same search unraced (one stage races nothing): every candidate on all 16 scenarios
    tune(
        "experiments/racing.toml",
        &full,
        "2",
        &["--set", "search.racing.stages=[16]"],
    );
    let (m, mf) = (json(&a, "manifest.json"), json(&full, "manifest.json"));
    let (raced, unraced) = (num(&m, "/episodes"), num(&mf, "/episodes"));
    let evals = num(&m, "/evaluations");
    assert!(
        raced < 16.0 * evals,
        "{raced} episodes for {evals} candidates"
    );
    // (4 scenarios convict few candidates; the main job saves more: docs/racing.md)
    assert!(raced < 0.95 * unraced, "raced {raced} vs unraced {unraced}");
    // raced-out rows hold at least the incumbent's objective: the best is a row scored on
    // every scenario, and the re-ranking's winner
    let best = json(&a, "best.json");
    let rr = &best["rerank"];
    assert_eq!(rr["scenarios"], 32);
    let cands = rr["candidates"].as_array().expect("candidates");
    assert!(cands.len() >= 2 && cands.len() <= 8, "{}", cands.len());
    let winner = cands
        .iter()
        .filter(|c| c["feasible"] == true)
        .min_by(|x, y| num(x, "/rerank_objective").total_cmp(&num(y, "/rerank_objective")))
        .expect("a feasible candidate");
    assert_eq!(winner["index"], best["index"]);
    for c in cands {
        let (lo, hi) = (num(c, "/rerank_ci95/0"), num(c, "/rerank_ci95/1"));
        assert!(lo <= hi, "{c}");
    }
}

#[test]
fn a_rerank_whose_best_fails_the_requirements_scores_the_next_groups() {
    // a band narrower than a count: every candidate is unsettled in many scenarios (an error of
    // other than zero counts), so
    // no group's best meets `verify.unsettled_rate`, and the re-ranking scores every group
    let (strict, lenient, one) = (tmp("strict"), tmp("lenient"), tmp("one"));
    let exp = "experiments/default.toml";
    let common = [
        "--set",
        "search.rerank.top=3",
        "--set",
        "search.rerank.rounds=3",
        "--set",
        "search.iterations=0",
        "--force",
    ];
    let unsettled = [
        "--set",
        "metrics.band_m=1e-9",
        "--set",
        "metrics.soak_s=1.0",
    ];
    tune(exp, &strict, "2", &[&common[..], &unsettled[..]].concat());
    let best = json(&strict, "best.json");
    let rr = &best["rerank"];
    assert_eq!(rr["rounds"], 3, "{rr}");
    let cands = rr["candidates"].as_array().expect("candidates");
    assert_eq!(cands.len(), 9);
    for c in cands {
        assert!(num(c, "/unsettled_rate") > 0.01, "{c}");
    }
    // the winner is the best of all nine, not of the first three
    let winner = cands
        .iter()
        .min_by(|x, y| {
            (x["feasible"] != true, num(x, "/rerank_objective"))
                .partial_cmp(&(y["feasible"] != true, num(y, "/rerank_objective")))
                .expect("numbers")
        })
        .expect("a candidate");
    assert_eq!(winner["index"], best["index"]);
    let report = read(&strict, "report.md");
    assert!(
        report.contains("so 2 more group(s) of the search's next best were scored"),
        "{report}"
    );
    // with requirements the best of the first group meets, one group and no `rounds`
    let lenient_sets = [
        "--set",
        "verify.unsettled_rate=1.0",
        "--set",
        "verify.limit_cycle_rate=1.0",
    ];
    tune(
        exp,
        &lenient,
        "2",
        &[&common[..], &unsettled[..], &lenient_sets[..]].concat(),
    );
    let rr = &json(&lenient, "best.json")["rerank"];
    assert_eq!(rr["candidates"].as_array().expect("candidates").len(), 3);
    assert!(rr.get("rounds").is_none(), "{rr}");
    // and `rounds = 1` is today's re-ranking of `top` rows
    let first = ["--set", "search.rerank.rounds=1"];
    tune(
        exp,
        &one,
        "2",
        &[&common[..], &unsettled[..], &first[..]].concat(),
    );
    let rr = &json(&one, "best.json")["rerank"];
    let firsts: Vec<_> = rr["candidates"].as_array().expect("candidates").clone();
    assert_eq!(firsts.len(), 3);
    assert_eq!(&firsts[..], &cands[..3]);
}

#[test]
fn design_only_racing_races_the_design_and_scores_every_optimizer_step_in_full() {
    // experiments/default.toml: the design raced, Nelder-Mead on every scenario
    let (design, whole, raced) = (tmp("d0"), tmp("d40"), tmp("all"));
    let exp = "experiments/default.toml";
    tune(exp, &design, "2", &["--set", "search.iterations=0"]);
    tune(exp, &whole, "2", &[]);
    tune("experiments/racing.toml", &raced, "2", &[]);
    let optimizer_rows = |d: &Path| {
        let evals = read(d, "evaluations.csv");
        evals
            .lines()
            .filter(|l| l.contains(",nelder-mead,"))
            .count()
    };
    let design_rows = |d: &Path| rows_of(d)[..128].to_vec();
    // the same raced design (Nelder-Mead's initial simplices come after it either way) ...
    assert_eq!(design_rows(&design), design_rows(&whole));
    let steps = optimizer_rows(&whole) - optimizer_rows(&design);
    assert!(steps > 20, "{steps} Nelder-Mead steps");
    // ... and every Nelder-Mead row took all 16 scenarios (no incumbent scored again for them)
    assert_eq!(episodes(&whole) - episodes(&design), 16.0 * steps as f64);
    let unraced_design = tmp("d0u");
    let one_stage = ["--set", "search.racing.stages=[16]"];
    tune(
        exp,
        &unraced_design,
        "2",
        &[&one_stage[..], &["--set", "search.iterations=0"]].concat(),
    );
    assert!(
        episodes(&design) < 0.9 * episodes(&unraced_design),
        "the design is raced"
    );
    // racing every batch takes fewer
    assert!(episodes(&raced) < episodes(&whole));
    assert!(read(&whole, "report.md").contains("the design raced over the scenarios"));
    // evaluations.csv says which scenarios each row met: a raced-out design row fewer than
    // the 16 (a stage of the race), a Nelder-Mead row all of them
    let evals = read(&whole, "evaluations.csv");
    let header: Vec<&str> = evals.lines().next().expect("header").split(',').collect();
    let at = |name: &str| header.iter().position(|h| *h == name).expect(name);
    let (met, stage) = (at("scenarios_met"), at("stage"));
    let rows: Vec<Vec<&str>> = evals
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    let met_of = |r: &Vec<&str>| r[met].parse::<usize>().expect("a count");
    assert!(
        rows.iter().all(|r| [8, 16].contains(&met_of(r))),
        "stages 8 and 16"
    );
    assert!(
        rows.iter().any(|r| r[stage] == "design" && met_of(r) < 16),
        "some raced out"
    );
    assert!(rows
        .iter()
        .filter(|r| r[stage] == "nelder-mead")
        .all(|r| met_of(r) == 16));
}

#[test]
fn best_json_gives_the_held_out_objectives_with_intervals() {
    let a = tmp("ci");
    tune("experiments/default.toml", &a, "2", &[]);
    let best = json(&a, "best.json");
    for who in ["/summary", "/baselines/p585", "/baselines/nl_p"] {
        let h = num(&best, &format!("{who}/holdout_objective"));
        let (lo, hi) = (
            num(&best, &format!("{who}/holdout_objective_ci95/0")),
            num(&best, &format!("{who}/holdout_objective_ci95/1")),
        );
        assert!(lo <= h && h <= hi, "{who}: {h} outside [{lo}, {hi}]");
    }
    // the paired difference to P-585 (a controller it beats by a lot): wholly below 0
    let d = &best["holdout_differences"]["p585"];
    assert!(num(d, "/raw_ci95/1") < 0.0, "{d}");
    assert!(num(d, "/raw_ci95/0") <= num(d, "/raw_difference"));
    let report = read(&a, "report.md");
    assert!(report.contains("95 % interval"), "{report}");
}

#[test]
fn bad_racing_and_rerank_keys_are_refused() {
    for (set, key) in [
        ("search.racing.stages=[16, 8]", "search.racing.stages"),
        ("search.racing.stages=[1, 8]", "search.racing.stages"),
        ("search.racing.confidence=1.5", "search.racing.confidence"),
        ("search.rerank.top=0", "search.rerank.top"),
        ("search.rerank.separation=2", "search.rerank.separation"),
        ("search.rerank.rounds=0", "search.rerank.rounds"),
        (
            "search.halving={after=[20, 10], keep=[2, 1]}",
            "search.halving.after",
        ),
        (
            "search.halving={after=[0], keep=[2]}",
            "search.halving.after",
        ),
        (
            "search.halving={after=[10], keep=[2, 1]}",
            "search.halving.keep",
        ),
        (
            "search.halving={after=[10, 20], keep=[1, 2]}",
            "search.halving.keep",
        ),
        (
            "search.halving={after=[10], keep=[0]}",
            "search.halving.keep",
        ),
        ("search.halving={after=[10]}", "keep"),
    ] {
        let d = tmp("bad");
        let out = ehatune(&[
            "tune",
            "experiments/racing.toml",
            "--quiet",
            "--out",
            d.to_str().expect("utf8"),
            "--set",
            set,
        ]);
        assert_eq!(out.status.code(), Some(2), "{set}");
        let e = String::from_utf8_lossy(&out.stderr);
        assert!(e.contains(key), "{set}: {e}");
        assert!(!d.exists(), "nothing written for {set}");
    }
    let d = tmp("shard");
    let out = ehatune(&[
        "sweep",
        "experiments/racing.toml",
        "--quiet",
        "--shard",
        "0/2",
        "--out",
        d.to_str().expect("utf8"),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("cannot be cut into shards"), "{e}");
    assert!(e.contains("--set search.racing.stages=[N]"), "{e}");
    // one stage races nothing: that sweep shards
    let d = tmp("shard1");
    let out = ehatune(&[
        "sweep",
        "experiments/racing.toml",
        "--quiet",
        "--shard",
        "0/2",
        "--set",
        "search.racing.stages=[64]",
        "--set",
        "search.candidates=8",
        "--set",
        "scenarios.count=4",
        "--out",
        d.to_str().expect("utf8"),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// The episodes a run's manifest counts.
fn episodes(d: &Path) -> f64 {
    num(&json(d, "manifest.json"), "/episodes")
}

/// The rows without their checksums (which cover the experiment) and indices.
fn rows_of(d: &Path) -> Vec<String> {
    read(d, "evaluations.csv")
        .lines()
        .skip(1)
        .map(|l| {
            let row = l.rsplit_once(',').map_or(l, |(row, _)| row);
            row.split_once(',')
                .map_or(row, |(_, rest)| rest)
                .to_string()
        })
        .collect()
}

#[test]
fn halving_continues_each_start_on_its_own_path_and_drops_the_worst() {
    let (alone, paused, all, halved) = (tmp("h1"), tmp("h1p"), tmp("h4"), tmp("h4h"));
    let exp = "experiments/default.toml";
    // one start paused at two rungs takes the same steps as one run straight through
    let none = ["--set", "search.halving={after=[], keep=[]}"];
    tune(
        exp,
        &alone,
        "2",
        &[&none[..], &["--set", "search.starts=1"]].concat(),
    );
    let rungs = "search.halving={after=[5, 17], keep=[1, 1]}";
    tune(
        exp,
        &paused,
        "2",
        &["--set", "search.starts=1", "--set", rungs],
    );
    assert_eq!(rows_of(&alone), rows_of(&paused));
    // two starts of four go on after 5 iterations: every row is one the unhalved search
    // evaluates (each start's path is its own), in fewer episodes, and the same on 1 thread
    let four = ["--set", "search.starts=4"];
    tune(exp, &all, "2", &[&four[..], &none[..]].concat());
    let halving = "search.halving={after=[5], keep=[2]}";
    tune(
        exp,
        &halved,
        "2",
        &[&four[..], &["--set", halving]].concat(),
    );
    let (full, some) = (rows_of(&all), rows_of(&halved));
    assert!(
        some.len() < full.len(),
        "{} of {} rows",
        some.len(),
        full.len()
    );
    let missing: Vec<_> = some.iter().filter(|r| !full.contains(r)).collect();
    assert!(
        missing.is_empty(),
        "rows no start would evaluate: {missing:?}"
    );
    assert!(episodes(&halved) < episodes(&all));
    let report = read(&halved, "report.md");
    assert!(report.contains("successive halving (after 5 iterations, the best 2 go on)"));
    let one = tmp("h4h1");
    tune(exp, &one, "1", &[&four[..], &["--set", halving]].concat());
    for f in ["evaluations.csv", "best.json", "history.csv"] {
        assert_eq!(read(&one, f), read(&halved, f), "{f}");
    }
}
