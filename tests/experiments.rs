//! Every experiment file loads and validates; the paper's nonlinear experiments behave as the
//! paper reports with the default (dwell-slip) friction. Bands, not points: friction
//! calibration against the paper is its own issue.

use ehatune_tests::{experiment_path, metrics};
use ehatune_tuner::Experiment;

fn all_files(dir: &std::path::Path, out: &mut Vec<std::path::PathBuf>) {
    for e in std::fs::read_dir(dir).expect("experiments/ exists") {
        let p = e.expect("dir entry").path();
        if p.is_dir() {
            all_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "toml") {
            out.push(p);
        }
    }
}

/// experiments/fmu/'s FMU, built by examples/fmu-plant/build.sh (a clean checkout has only its
/// source) into a folder of this test's, removed when the test ends.
struct BuiltFmu(std::path::PathBuf);

impl BuiltFmu {
    fn new() -> Self {
        let dir = std::env::temp_dir().join(format!("ehatune-{}-hand-fmu", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let fmu = dir.join("hand_eha.fmu");
        let script = experiment_path("../examples/fmu-plant/build.sh");
        let out = std::process::Command::new("bash")
            .arg(&script)
            .arg(&fmu)
            .output()
            .expect("bash runs");
        assert!(
            out.status.success(),
            "{}: {}",
            script.display(),
            String::from_utf8_lossy(&out.stderr)
        );
        Self(fmu)
    }
}

impl Drop for BuiltFmu {
    fn drop(&mut self) {
        if let Some(d) = self.0.parent() {
            let _ = std::fs::remove_dir_all(d);
        }
    }
}

#[test]
fn every_experiment_file_validates() {
    let mut files = vec![];
    all_files(&experiment_path(""), &mut files);
    assert!(files.len() >= 8, "{files:?}");
    let mut built: Option<BuiltFmu> = None;
    for f in files {
        // an experiment of a user's FMU plant validates with that FMU built
        let text = std::fs::read_to_string(&f).expect("experiment text");
        let sets = match text.contains("fmu = \"hand_eha.fmu\"") {
            true => {
                let fmu = &built.get_or_insert_with(BuiltFmu::new).0;
                vec![format!("plant.fmu={:?}", fmu.display().to_string())]
            }
            false => vec![],
        };
        if let Err(e) = Experiment::load(&f, &sets) {
            panic!("{}: {e}", f.display());
        }
    }
    assert!(
        built.is_some(),
        "no experiment of experiments/fmu/ was validated"
    );
}

#[test]
fn p585_rises_in_0_3_s_and_ends_a_count_or_two_off() {
    let m = metrics("paper/p585.toml", &[]);
    assert!((m.rise_time_s.unwrap() - 0.3).abs() < 0.05, "{m:?}");
    let tail = m.max_abs_error_tail_m;
    assert!(
        (1e-6..=3e-6).contains(&tail),
        "steady-state error band [1, 3] µm: {tail}"
    );
}

#[test]
fn nl_p_is_on_target_by_2_s() {
    let m = metrics("paper/nl-p.toml", &[]);
    assert!(m.settling_time_s.is_some_and(|t| t < 2.0), "{m:?}");
    assert!(!m.limit_cycle);
}

#[test]
fn nl_i_hunts_at_ki_1000_and_1500_but_not_500() {
    assert!(!metrics("paper/nl-i.toml", &[]).limit_cycle);
    for ki in ["controller.ki=1000", "controller.ki=1500"] {
        let m = metrics("paper/nl-i.toml", &[ki]);
        assert!(m.limit_cycle, "{ki}: {m:?}");
        assert!(
            m.limit_cycle_amplitude_m >= 2e-6 && m.limit_cycle_amplitude_m <= 4e-6,
            "{ki}: {m:?}"
        );
        let p = m.limit_cycle_period_s.unwrap();
        assert!((3.0..8.0).contains(&p), "{ki}: period {p}");
    }
}

#[test]
fn micro_step_lands_on_target() {
    let m = metrics("paper/micro-step.toml", &[]);
    assert_eq!(m.final_error_m, 0.0);
    assert!(m.settling_time_s.is_some_and(|t| t < 1.0), "{m:?}");
}

#[test]
fn hammer_blows_are_rejected_to_within_a_micrometre() {
    let m = metrics("paper/hammer.toml", &[]);
    assert_eq!(m.recovery_times_s.len(), 3);
    for r in &m.recovery_times_s {
        assert!(r.is_some_and(|t| t < 1.5), "{m:?}");
    }
}

/// The paper's "≈ 40 N" is the peak of A·ΔP during the blow; hammer.toml's input pulses are
/// sized so that this measured force is 30-50 N and the load visibly moves (Fig. 16).
#[test]
fn hammer_blows_peak_near_40_n_of_hydraulic_force() {
    let e = ehatune_tests::load("paper/hammer.toml", &[]);
    let (r, s) = ehatune_tuner::simulate::simulate(&e, true);
    let blows = ehatune_tuner::measure_blows(
        &s,
        &e.event_times(),
        &r.metrics.recovery_times_s,
        e.config.plant.area,
    );
    assert_eq!(blows.len(), 3);
    for b in &blows {
        assert!(
            (30.0..=50.0).contains(&b.peak_hydraulic_force_n),
            "A·ΔP peak {b:?}"
        );
        // the column lets 40 N move the load about 40 / 1.76 ≈ 23 µm
        assert!(
            (10e-6..=40e-6).contains(&b.peak_displacement_m),
            "displacement {b:?}"
        );
    }
    // the literal reading (a 40 N input pulse of 10 ms) gives less hydraulic force and
    // hardly moves the load
    let e = ehatune_tests::load(
        "paper/hammer.toml",
        &["disturbance.force.impulses=[{ time_s = 0.5, peak = 40.0, duration_s = 0.01 }]"],
    );
    let (r, s) = ehatune_tuner::simulate::simulate(&e, true);
    let weak = ehatune_tuner::measure_blows(
        &s,
        &e.event_times(),
        &r.metrics.recovery_times_s,
        e.config.plant.area,
    );
    assert!(
        weak[0].peak_displacement_m < 10e-6
            && weak[0].peak_hydraulic_force_n < blows[0].peak_hydraulic_force_n,
        "{weak:?}"
    );
}
