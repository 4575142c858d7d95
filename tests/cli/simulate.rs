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

/// The columns of a trace CSV, by name.
fn columns(path: &std::path::Path) -> std::collections::BTreeMap<String, Vec<f64>> {
    let text = std::fs::read_to_string(path).expect("trace written");
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .expect("header")
        .split(',')
        .map(String::from)
        .collect();
    let mut cols: std::collections::BTreeMap<String, Vec<f64>> =
        header.iter().map(|h| (h.clone(), vec![])).collect();
    for l in lines {
        for (h, v) in header.iter().zip(l.split(',')) {
            cols.get_mut(h)
                .expect("column")
                .push(v.parse().expect("number"));
        }
    }
    cols
}

#[test]
fn an_open_loop_command_drives_the_plant_as_the_rig_would_record_it() {
    let dir = crate::TempDir::new("command");
    std::fs::create_dir_all(&*dir).expect("temp dir");
    let exp = "experiments/paper/p585.toml";
    // a doublet: +3 V for 50 ms from 0.1 s, then -3 V for 50 ms (as `plan` writes one)
    let mut csv = String::from("t_s,u_v\n");
    for k in 0..500 {
        let t = k as f64 * 1e-3;
        let u = match k {
            100..150 => 3.0,
            150..200 => -3.0,
            _ => 0.0,
        };
        csv.push_str(&format!("{t},{u}\n"));
    }
    let cmd = dir.join("doublet.csv");
    std::fs::write(&cmd, csv).expect("write");
    let (a, b) = (dir.join("a.csv"), dir.join("b.csv"));
    for t in [&a, &b] {
        let out = ehatune(&[
            "simulate",
            exp,
            "--command",
            cmd.to_str().expect("utf8"),
            "--set",
            "duration_s=0.8",
            "--trace",
            t.to_str().expect("utf8"),
        ]);
        crate::ok(&out, "simulate --command");
        assert!(String::from_utf8_lossy(&out.stdout).contains("open loop"));
    }
    assert_eq!(std::fs::read(&a).expect("a"), std::fs::read(&b).expect("b"));
    let c = columns(&a);
    // one row per sample of duration_s; the command as written, the last value held
    assert_eq!(c["t_s"].len(), 801);
    for (k, u) in c["u_v"].iter().enumerate() {
        let want = match k {
            100..150 => 3.0,
            150..200 => -3.0,
            _ => 0.0,
        };
        assert_eq!(*u, want, "sample {k}");
    }
    // no controller: the load moves out under the pulse and no loop brings it back to 0
    let x = &c["x_m"];
    let peak = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(peak > 1e-4, "peak {peak}");
    assert!(x[..100].iter().all(|v| *v == 0.0), "moved before the pulse");
    // a zero command never moves the load
    let zero = dir.join("zero.csv");
    std::fs::write(&zero, "t_s,u_v\n0,0\n0.001,0\n").expect("write");
    let z = dir.join("z.csv");
    let out = ehatune(&[
        "simulate",
        exp,
        "--command",
        zero.to_str().expect("utf8"),
        "--trace",
        z.to_str().expect("utf8"),
    ]);
    crate::ok(&out, "zero command");
    assert!(columns(&z)["x_m"].iter().all(|v| *v == 0.0));
    // bad commands name the file, the line and the column
    for (text, needle) in [
        ("t_s,volts\n0,0\n0.001,1\n", "column `u_v`: missing"),
        ("t_s,u_v\n0,0\n0.002,1\n", "line 3, column `t_s`"),
        ("t_s,u_v\n0,0\n0.001,abc\n", "`abc` is not a number"),
    ] {
        let bad = dir.join("bad.csv");
        std::fs::write(&bad, text).expect("write");
        let out = ehatune(&["simulate", exp, "--command", bad.to_str().expect("utf8")]);
        assert_eq!(out.status.code(), Some(2), "{text}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("bad.csv") && err.contains(needle), "{err}");
    }
    let out = ehatune(&[
        "simulate",
        exp,
        "--command",
        cmd.to_str().expect("utf8"),
        "--scenarios",
        "4",
    ]);
    assert_eq!(out.status.code(), Some(2));
}
