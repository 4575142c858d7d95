use crate::{ehatune, json, num, root};

#[test]
fn simulate_json_has_contract_keys() {
    let v = json(&["simulate", "experiments/paper/p585.toml", "--json"]);
    for k in [
        "rise_time_s",
        "overshoot_pct",
        "final_error_m",
        "max_abs_error_tail_m",
        "band_m",
    ] {
        num(&v, &format!("/{k}"));
    }
    assert!(v.get("settling_time_s").is_some());
    assert!(v["limit_cycle"].is_boolean());
    assert!((num(&v, "/rise_time_s") - 0.3).abs() < 0.05);
}

#[test]
fn simulate_static_errors_without_friction_within_1_pct() {
    let v = json(&[
        "simulate",
        "experiments/paper/flow-disturbance.toml",
        "--set",
        "friction.model=none",
        "--set",
        "encoder.resolution=0",
        "--json",
    ]);
    assert!((num(&v, "/final_error_m").abs() / 24.9e-6 - 1.0).abs() < 0.01);
    let v = json(&[
        "simulate",
        "experiments/paper/force-disturbance.toml",
        "--set",
        "friction.model=none",
        "--set",
        "encoder.resolution=0",
        "--json",
    ]);
    assert!((num(&v, "/final_error_m").abs() / 74.5e-6 - 1.0).abs() < 0.01);
}

#[test]
fn trace_has_one_row_per_sample_and_documented_columns() {
    let dir = crate::TempDir::new("trace");
    std::fs::create_dir_all(&*dir).expect("temp dir");
    let path = dir.join("t.csv");
    let out = ehatune(&[
        "simulate",
        "experiments/paper/micro-step.toml",
        "--trace",
        path.to_str().expect("utf8"),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&path).expect("trace written");
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("t_s,x_ref_m,x_m,x_meas_m,v_m_s,dp_pa,u_v,w_p_rad_s,f_friction_n,f_dis_n,q_dis_m3_s")
    );
    assert_eq!(lines.count(), 2001, "2 s at 1 ms, both ends included");
    let _ = std::fs::remove_dir_all(&dir);
    assert!(root().join("experiments").exists());
}

/// A noisy encoder (0.3-0.5 µm RMS on 1 µm counts) does not make the nonlinear proportional's
/// still load cycle, and the stick-slip hunting of the nonlinear integral at K_i = 1500 is still
/// found with the period of the load's own slips (6.4-6.8 s with noise, 5.7 s without: the
/// noise dithers the stick phase).
#[test]
fn encoder_noise_neither_invents_nor_hides_a_limit_cycle() {
    for noise in ["3e-7", "5e-7"] {
        let n = format!("encoder.noise={noise}");
        let v = json(&[
            "simulate",
            "experiments/paper/nl-p.toml",
            "--set",
            &n,
            "--json",
        ]);
        assert_eq!(v["limit_cycle"], false, "nl-p, noise {noise}: {v}");
        let v = json(&[
            "simulate",
            "experiments/paper/nl-i.toml",
            "--set",
            "controller.ki=1500",
            "--set",
            &n,
            "--json",
        ]);
        assert_eq!(v["limit_cycle"], true, "nl-i 1500, noise {noise}: {v}");
        let p = num(&v, "/limit_cycle_period_s");
        assert!(
            (5.0..7.5).contains(&p),
            "nl-i 1500, noise {noise}: period {p} s"
        );
    }
    for ki in ["1000", "1500"] {
        let k = format!("controller.ki={ki}");
        let v = json(&[
            "simulate",
            "experiments/paper/nl-i.toml",
            "--set",
            &k,
            "--json",
        ]);
        assert_eq!(v["limit_cycle"], true, "nl-i {ki} without noise");
    }
}

/// `--per-scenario` writes one row per scenario with its draws and metrics; `--scenario I`
/// replays row I as one episode with the same metrics.
#[test]
fn per_scenario_rows_replay_as_single_episodes() {
    let d = crate::TempDir::new("per-scenario");
    let f = d.join("per.csv");
    let fs = f.to_str().expect("utf8");
    let out = ehatune(&[
        "simulate",
        "experiments/default.toml",
        "--scenarios",
        "6",
        "--per-scenario",
        fs,
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&f).expect("per-scenario file");
    let mut r = csv::Reader::from_reader(text.as_bytes());
    let header = r.headers().expect("header").clone();
    for col in [
        "scenario",
        "plant.mass",
        "friction.static",
        "settling_time_s",
        "limit_cycle",
    ] {
        assert!(header.iter().any(|h| h == col), "{col} in {header:?}");
    }
    let rows: Vec<csv::StringRecord> = r.records().map(|x| x.expect("row")).collect();
    assert_eq!(rows.len(), 6);
    let col = |name: &str| header.iter().position(|h| h == name).expect("column");
    for i in [0usize, 4] {
        let v = json(&[
            "simulate",
            "experiments/default.toml",
            "--scenario",
            &i.to_string(),
            "--json",
        ]);
        let want = &rows[i][col("settling_time_s")];
        let got = v["settling_time_s"]
            .as_f64()
            .map(|x| x.to_string())
            .unwrap_or_default();
        assert_eq!(got, want, "scenario {i}");
        assert_eq!(
            v["iae_m_s"].to_string(),
            rows[i][col("iae_m_s")],
            "scenario {i}"
        );
    }
}

/// A diverged episode is said so and exits 1 (its tail figures are not a steady state).
#[test]
fn a_diverged_episode_exits_1() {
    let out = ehatune(&[
        "simulate",
        "experiments/paper/p585.toml",
        "--set",
        "controller.kp=0",
        "--set",
        "friction.model=none",
        "--set",
        "duration_s=10",
        "--set",
        "disturbance.force.steps=[{ time_s = 0.0, size = 50000.0 }]",
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stdout).contains("DIVERGED"));
    assert!(String::from_utf8_lossy(&out.stderr).contains("diverged"));
}

/// `simulate --plot` draws the five panels of one episode; it is refused with --scenarios and
/// over its own experiment.
#[test]
fn simulate_plot_draws_the_episode() {
    let tmp = super::TempDir::new("simulate-plot");
    std::fs::create_dir_all(&*tmp).expect("temp folder");
    let svg = tmp.join("nlp.svg");
    let out = super::ehatune(&[
        "simulate",
        "experiments/paper/nl-p.toml",
        "--plot",
        svg.to_str().expect("UTF-8"),
    ]);
    assert!(out.status.success(), "{out:?}");
    let text = std::fs::read_to_string(&svg).expect("the SVG");
    for title in [
        "position (mm)",
        "zoom: ±10 µm (±10 counts)",
        "U (V)",
        "ΔP (MPa)",
        "force (N)",
        "encoder (1 µm)",
    ] {
        assert!(text.contains(title), "no `{title}` in the plot");
    }
    let bad = super::ehatune(&[
        "simulate",
        "experiments/paper/nl-p.toml",
        "--scenarios",
        "4",
        "--plot",
        svg.to_str().expect("UTF-8"),
    ]);
    assert_eq!(bad.status.code(), Some(2), "{bad:?}");
    let over = super::ehatune(&[
        "simulate",
        "experiments/paper/nl-p.toml",
        "--plot",
        "experiments/paper/nl-p.toml",
    ]);
    assert_eq!(over.status.code(), Some(2), "{over:?}");
}
