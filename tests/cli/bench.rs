//! `bench`: the JSON contract and the fast path's accuracy against a 10× finer reference
//! (a small set here; `ehatune bench` runs the full one).

use crate::{json, num};

#[test]
fn bench_reports_throughput_and_the_fast_path_matches_the_fine_reference() {
    let v = json(&[
        "bench",
        "--candidates",
        "12",
        "--scenarios",
        "6",
        "--duration",
        "3",
        "--threads",
        "2",
        "--json",
    ]);
    assert_eq!(num(&v, "/episodes"), 72.0);
    assert_eq!(num(&v, "/threads"), 2.0);
    // the episodes timed, for another evaluator to run (examples/python/throughput.py)
    let w = &v["workload"];
    assert_eq!(w["candidates"].as_array().map(Vec::len), Some(12), "{v}");
    assert!(
        w["experiment_toml"]
            .as_str()
            .is_some_and(|t| t.contains("count = 6")),
        "{v}"
    );
    for k in [
        "wall_s",
        "episodes_per_s",
        "episodes_per_s_per_thread",
        "samples_per_s_per_thread",
    ] {
        assert!(num(&v, &format!("/{k}")) > 0.0, "{k}");
    }
    // settling within 2 ms on ≥ 95 % of episodes, final reading identical on ≥ 99 %
    assert!(
        num(&v, "/accuracy/settling_within_2ms_fraction") >= 0.95,
        "{v}"
    );
    assert!(
        num(&v, "/accuracy/final_reading_identical_fraction") >= 0.99,
        "{v}"
    );
}
