//! A tune on a rig that is not the paper's: the report describes that rig, the experiment's own
//! controller is a baseline, and the firmware is scaled to the rig's DAC.

use super::{ehatune, TempDir};

const RIG: &str = "experiments/examples/rig-60kg.toml";

/// A shorter search than the rig's own (16 design points, one short Nelder-Mead start).
const SHORT: [&str; 6] = [
    "--set",
    "search.candidates=16",
    "--set",
    "search.starts=1",
    "--set",
    "search.iterations=4",
];

fn tune(out: &std::path::Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec![
        "tune",
        RIG,
        "--quiet",
        "--out",
        out.to_str().expect("UTF-8"),
    ];
    args.extend(extra);
    let o = ehatune(&args);
    assert!(o.status.success(), "{o:?}");
    o
}

/// The report of the 60 kg rig: its plant, its 0.5 µm encoder, its 5 mm steps, its own
/// `[controller]` as a baseline row; nothing of the paper's rig where it does not apply.
#[test]
fn report_of_a_non_paper_rig_describes_that_rig() {
    let tmp = TempDir::new("rig-report");
    let run = tmp.join("run");
    let o = tune(&run, &[]);
    let md = std::fs::read_to_string(run.join("report.md")).expect("report.md");
    for absent in [
        "paper's EHA",
        "1 µm encoder",
        "10 mm",
        "DwellSlip",
        "NelderMead",
        "FeasibilityFirst",
        "1 threads",
    ] {
        assert!(!md.contains(absent), "the report says `{absent}`:\n{md}");
    }
    for present in [
        "Plant: M = 60 kg",
        "a 0.5 µm encoder",
        "the controller at 2000 Hz (T_s = 0.5 ms)",
        "friction `dwell-slip`",
        "then nelder-mead (2 starts × 40 iterations)",
        "The 5 mm step of the tuned controller",
        "the 0.5 µm encoder reading",
        "`controller` is the experiment's own `[controller]` (P 400 V/m)",
        "\n| controller | ",
    ] {
        assert!(md.contains(present), "the report lacks `{present}`:\n{md}");
    }
    // the best switched gain sits at its lower bound 0: said on stderr and in the report
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("search.free.switched_gain.low"), "{err}");
    assert!(md.contains("**Warning:** the best `switched_gain`"), "{md}");
    // the ±5 V drive is the DAC's full scale: the firmware's limit is the 16-bit maximum
    let h = std::fs::read_to_string(run.join("firmware/ehatune_controller.h")).expect(".h");
    assert!(h.contains("#define EHATUNE_U_MAX_DAC 32767L"), "{h}");
    assert!(
        md.contains("the firmware clamps at ±32767 counts (the DAC spans ±32767)"),
        "{md}"
    );
    // the old ±10 V scale is named as wasting half the DAC
    let e = ehatune(&[
        "export",
        run.to_str().expect("UTF-8"),
        "--dac-scale",
        "3.0518509e-4",
        "--out",
        tmp.join("fw10").to_str().expect("UTF-8"),
    ]);
    assert!(e.status.success(), "{e:?}");
    let err = String::from_utf8_lossy(&e.stderr);
    assert!(
        err.contains("uses ±16383 of the 16-bit DAC's ±32767 counts"),
        "{err}"
    );
}

/// `[export] dac_bits` and `dac_full_scale_v` set the firmware's scaling; a DAC that cannot
/// reach the plant's range is clamped and named.
#[test]
fn export_section_sets_the_dac() {
    let tmp = TempDir::new("rig-dac");
    let run = tmp.join("run");
    tune(
        &run,
        &[&["--set", "export.dac_bits=12"][..], &SHORT].concat(),
    );
    let h = std::fs::read_to_string(run.join("firmware/ehatune_controller.h")).expect(".h");
    assert!(h.contains("#define EHATUNE_U_MAX_DAC 2047L"), "{h}");
    let run2 = tmp.join("run2");
    let o = tune(
        &run2,
        &[&["--set", "export.dac_full_scale_v=2.5"][..], &SHORT].concat(),
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("beyond the 16-bit DAC's ±32767"), "{err}");
    let h = std::fs::read_to_string(run2.join("firmware/ehatune_controller.h")).expect(".h");
    assert!(h.contains("#define EHATUNE_U_MAX_DAC 32767L"), "{h}");
    let bad = ehatune(&["analyze", RIG, "--set", "export.dac_bits=4"]);
    assert_eq!(bad.status.code(), Some(2), "{bad:?}");
    assert!(String::from_utf8_lossy(&bad.stderr).contains("export.dac_bits"));
}
