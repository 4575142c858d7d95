//! `ehatune paper`: every row of the paper's table (docs/paper.md) within its stated tolerance, except the
//! hammer recovery time (≈ 1 s in the paper), which no friction model tried reproduces; that
//! row is asserted to its documented miss instead (recovered, but in well under 1 s).

use crate::ehatune;

#[test]
fn paper_table_rows_pass_and_the_report_renders() {
    let out_dir = crate::TempDir::new("paper");
    let out = ehatune(&["paper", "--json", "--out", out_dir.to_str().expect("utf8")]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    let rows = v["rows"].as_array().expect("rows");
    assert_eq!(rows.len(), 14);
    for r in rows {
        let what = r["what"].as_str().unwrap_or("");
        if what.starts_with("three ≈ 40 N hammer") {
            assert_eq!(
                r["pass"], false,
                "if the hammer row passes now, update the note and this test"
            );
            assert!(
                r["ehatune"]
                    .as_str()
                    .is_some_and(|s| s.contains("A·ΔP peaks")
                        && s.contains("back within 1 µm after")
                        && !s.contains("never")),
                "{r}"
            );
        } else {
            assert_eq!(
                r["pass"], true,
                "{what}: paper {} vs ehatune {} ({})",
                r["paper"], r["ehatune"], r["tolerance"]
            );
        }
    }
    let md = std::fs::read_to_string(out_dir.join("report.md")).expect("report.md");
    for svg in [
        "fig7.svg",
        "fig9.svg",
        "fig11.svg",
        "fig12.svg",
        "fig14.svg",
        "fig15.svg",
        "fig16.svg",
        "whatif-rail.svg",
        "whatif-leak.svg",
    ] {
        assert!(md.contains(&format!("]({svg})")), "{svg} referenced");
        let text = std::fs::read_to_string(out_dir.join(svg)).expect("svg written");
        assert!(
            text.contains("<svg") && (text.contains("µm") || text.contains("mm")),
            "{svg} has labelled axes"
        );
    }
    assert!(md.contains("13 of 14 rows pass"));
    // the hammer study: every blow shape at three friction levels, each recovered, none in
    // the paper's ≈ 1 s (the documented miss)
    let study = v["hammer_study"].as_array().expect("hammer_study");
    assert_eq!(study.len(), 27);
    let (mut near_40, mut in_band) = (0, 0);
    for case in study {
        for b in case["blows"].as_array().expect("blows") {
            let f = b["peak_hydraulic_force_n"].as_f64().expect("force");
            let t = b["recovery_s"].as_f64().expect("recovered");
            assert!(t < 1.5, "{case}");
            if (30.0..=50.0).contains(&f) {
                near_40 += 1;
            }
            if (0.5..=1.5).contains(&t) {
                in_band += 1;
            }
        }
    }
    assert!(near_40 >= 9, "{near_40} blows near 40 N");
    // the documented miss: only a few blows of 81 take the paper's ≈ 1 s
    assert!(
        in_band <= 8,
        "{in_band} of 81 blows in 0.5-1.5 s: update the note"
    );
    assert!(md.contains("## The hammer row (Fig. 16)"));
    assert!(md.contains("](hammer-study.svg)"));
    let svg = std::fs::read_to_string(out_dir.join("hammer-study.svg")).expect("svg");
    assert!(svg.contains("A·ΔP") && svg.contains("(s)"));
    for case in ["friction ±20 %", "bulk modulus ±30 %", "40 kg load"] {
        assert!(md.contains(case), "robustness row {case}");
    }
}
