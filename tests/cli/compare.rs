//! `compare`: runs side by side, and their overlaid step responses.

use super::{ehatune, TempDir, SMALL};

#[test]
fn compare_shows_two_runs_side_by_side() {
    let tmp = TempDir::new("compare");
    let (a, b) = (tmp.join("a"), tmp.join("b"));
    for (dir, seed) in [(&a, "seed=1"), (&b, "seed=2")] {
        let mut args = vec![
            "tune",
            "experiments/default.toml",
            "--quiet",
            "--set",
            seed,
            "--out",
        ];
        args.push(dir.to_str().expect("UTF-8"));
        args.extend(SMALL);
        let o = ehatune(&args);
        assert!(o.status.success(), "{o:?}");
    }
    let svg = tmp.join("cmp.svg");
    let (a_s, b_s) = (a.to_str().expect("UTF-8"), b.to_str().expect("UTF-8"));
    let out = ehatune(&["compare", a_s, b_s, "--plot", svg.to_str().expect("UTF-8")]);
    assert!(out.status.success(), "{out:?}");
    let text = String::from_utf8_lossy(&out.stdout);
    for want in [
        "A: ",
        "B: ",
        "kp",
        "held-out objective",
        "min GM (dB)",
        "settling p90 (s)",
    ] {
        assert!(text.contains(want), "no `{want}` in:\n{text}");
    }
    // each run's best kp, as best.json has it
    for dir in [&a, &b] {
        let best: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("best.json")).expect("best"))
                .expect("JSON");
        let kp = best["parameters"]["kp"].as_f64().expect("kp");
        assert!(
            text.contains(&format!("{kp:.5e}")),
            "kp {kp} not shown:\n{text}"
        );
    }
    let plot = std::fs::read_to_string(&svg).expect("the plot");
    assert!(plot.contains("10 mm step") && plot.contains("position − target (µm)"));
    let json = ehatune(&["compare", a_s, b_s, "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&json.stdout).expect("JSON");
    assert_eq!(v.as_array().map(Vec::len), Some(2));
    // one run, or a folder that is not a run: usage errors
    assert_eq!(ehatune(&["compare", a_s]).status.code(), Some(2));
    let not_run = ehatune(&["compare", a_s, tmp.to_str().expect("UTF-8")]);
    assert_eq!(not_run.status.code(), Some(2), "{not_run:?}");
    // the plot may not overwrite a file of a run
    let over = ehatune(&[
        "compare",
        a_s,
        b_s,
        "--plot",
        a.join("best.json").to_str().expect("UTF-8"),
    ]);
    assert_eq!(over.status.code(), Some(2), "{over:?}");
}
