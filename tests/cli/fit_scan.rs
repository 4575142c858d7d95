//! `ehatune fit`'s scan (`[fit.scan]`): a loss with thresholds (where a worn stretch of rail
//! starts and ends, a relief valve) has minima Nelder-Mead's simplex does not leave; rounds
//! of a scan along each key's whole range and a fresh simplex get past them.

use crate::fit::{example_of, fit, json};

#[test]
fn the_scan_leaves_the_simplex_s_local_minimum_on_a_worn_rail() {
    // the example rig with a stretch of rail at 2.5 × the friction from 2 to 6 mm and a
    // 3 MPa relief valve; the fit frees both, starting from a rig.toml that has neither
    let d = example_of(
        "fit-scan",
        &[
            "friction.segment={ start = 2e-3, end = 6e-3, factor = 2.5 }",
            "plant.relief_pressure=3e6",
        ],
    );
    let out = d.join("run");
    let o = fit(
        &d,
        &out,
        &[
            "friction.segment={ start = 1e-3, end = 8e-3, factor = 1.0 }",
            "plant.relief_pressure=8e6",
            "fit.free.\"friction.segment.start\"={ low = 0.0, high = 5e-3 }",
            "fit.free.\"friction.segment.end\"={ low = 5.5e-3, high = 1e-2 }",
            "fit.free.\"friction.segment.factor\"={ low = 1.0, high = 4.0 }",
            "fit.free.\"plant.relief_pressure\"={ low = 1e6, high = 2e7, scale = \"log\" }",
            "fit.intervals.replicates=0",
            "search.candidates=256",
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // the rows before the first scan are the fit without it
    let evals = std::fs::read_to_string(out.join("evaluations.csv")).expect("evaluations");
    let header: Vec<&str> = evals.lines().next().expect("header").split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).expect(name);
    let (stage, objective) = (col("stage"), col("objective"));
    let rows: Vec<(String, f64)> = (evals.lines().skip(1))
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (
                f[stage].to_owned(),
                f[objective].parse().expect("objective"),
            )
        })
        .collect();
    let first_scan = rows.iter().position(|r| r.0 == "scan").expect("a scan");
    let without = (rows[..first_scan].iter().map(|r| r.1)).fold(f64::INFINITY, f64::min);
    let scanned = rows.iter().filter(|r| r.0 == "scan").count();
    // 8 keys × 24 points a round
    assert_eq!(scanned % (8 * 24), 0, "{scanned}");
    assert!(scanned >= 2 * 8 * 24, "{scanned}");
    let f = json(&out.join("fit.json"));
    let loss = f["loss"].as_f64().expect("loss");
    assert!(
        loss < 0.6 * without,
        "{loss} against {without} without the scan"
    );
    let value = |key: &str| {
        (f["parameters"].as_array().expect("parameters").iter())
            .find(|p| p["name"] == key)
            .and_then(|p| p["value"].as_f64())
            .expect(key)
    };
    // these recordings never open the valve: the fit says so, and not that wider bounds
    // would find it
    let relief_p = (f["parameters"].as_array().expect("parameters").iter())
        .find(|p| p["name"] == "plant.relief_pressure")
        .expect("the relief pressure");
    let relief = relief_p["warning"]
        .as_str()
        .expect("a warning on the relief pressure");
    assert!(
        !relief.contains("widen the bounds")
            && (relief.contains("weakly identified") || relief.contains("do not show it")),
        "{relief}"
    );
    // and its interval is not the refits' narrow spread: it spans the flat slice, 50 % in
    let v = relief_p["value"].as_f64().expect("value");
    let (lo, hi) = (
        relief_p["interval_low"].as_f64().expect("lo"),
        relief_p["interval_high"].as_f64().expect("hi"),
    );
    assert!(relief_p["unidentified"] == true, "{relief_p}");
    assert!(lo <= v && (hi - lo) >= 0.45 * v, "{lo} .. {hi} around {v}");
    for (key, truth, tol) in [
        ("friction.segment.start", 2e-3, 0.01),
        ("friction.segment.end", 6e-3, 0.01),
        ("friction.segment.factor", 2.5, 0.15),
    ] {
        let v = value(key);
        assert!((v / truth - 1.0).abs() < tol, "{key} = {v}, truth {truth}");
    }
}
