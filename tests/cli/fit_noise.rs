//! The fit's features under encoder noise: a load that creeps its last counts to the target
//! under a flickering reading is no limit cycle, on the recording or on a replay.

use crate::fit::{example_drawn, fit, json};

/// A rig whose 5 mm/s ramp ends with the load creeping 7 counts to 1 through its final hold,
/// recorded without the pressure column (`fit.loss.force = 0`: positions alone). Read raw,
/// the creep under the encoder's flicker counted as an 8-count limit cycle; a replay with
/// another noise realisation did not "hunt", and the fit moved Coulomb to +40 % (interval
/// ±14 %) until it did. Following the filtered reading, the recording shows no cycle and the
/// fit's Coulomb interval holds the truth.
#[test]
fn a_creeping_load_under_encoder_noise_is_no_limit_cycle_and_coulomb_holds() {
    let (fc, fs, b, beta) = (11.80616, 23.12306, 1762.1467, 1.804875e8);
    let d = example_drawn("fit-noise-creep", (fc, fs, b, beta));
    let out = d.join("run");
    let o = fit(&d, &out, &["fit.loss.force=0"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let f = json(&out.join("fit.json"));
    let traces = f["traces"].as_array().expect("traces");
    let ramp = (traces.iter())
        .find(|t| t["csv"].as_str().is_some_and(|c| c.contains("ramp")))
        .expect("the ramp trace");
    let measured = &ramp["loss"]["measured"];
    assert_eq!(
        measured["cycle_amplitude_counts"].as_f64(),
        Some(0.0),
        "{measured}"
    );
    let p = (f["parameters"].as_array().expect("parameters").iter())
        .find(|p| p["name"] == "friction.coulomb")
        .expect("coulomb");
    let (v, lo, hi) = (
        p["value"].as_f64().expect("value"),
        p["interval_low"].as_f64().expect("lo"),
        p["interval_high"].as_f64().expect("hi"),
    );
    assert!(
        lo <= fc && fc <= hi,
        "Coulomb {v} ({lo} .. {hi}), truth {fc}"
    );
    assert!((v / fc - 1.0).abs() < 0.15, "Coulomb {v}, truth {fc}");
}
