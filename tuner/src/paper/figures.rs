//! The paper's figures (7, 9, 11, 12, 14, 15, 16) redrawn from the table's runs.

use std::path::Path;

use ehatune_sim::episode::Sample;

use crate::plots::{self, Line};
use crate::reference::Traces;

/// Writes every figure into `out`.
pub fn write_all(out: &Path, traces: &Traces) -> anyhow::Result<()> {
    linear_and_p585(out, traces)?;
    nonlinear_integral(out, traces)?;
    nl_p_micro_steps_and_hammer(out, traces)
}

/// Zoomed lines: true position and encoder reading minus `target`, in µm.
pub fn zoom(label: &str, s: &[Sample], color: usize, t_max: f64) -> Vec<Line> {
    let w: Vec<&Sample> = s.iter().filter(|x| x.t_s <= t_max).collect();
    vec![
        Line {
            label: format!("{label} (true)"),
            points: w
                .iter()
                .map(|x| (x.t_s, (x.x_m - x.x_ref_m) * 1e6))
                .collect(),
            color,
            steps: false,
            dashed: false,
        },
        Line {
            label: format!("{label} (encoder)"),
            points: w
                .iter()
                .map(|x| (x.t_s, (x.x_meas_m - x.x_ref_m) * 1e6))
                .collect(),
            color,
            steps: true,
            dashed: true,
        },
    ]
}

/// Figs. 7 and 9: the linear step and P 585 near steady state.
fn linear_and_p585(out: &Path, traces: &Traces) -> anyhow::Result<()> {
    let fig7: Vec<(f64, f64)> = traces
        .linear_step_m
        .iter()
        .enumerate()
        .map(|(i, v)| (i as f64 * 1e-4, v * 1e3))
        .collect();
    plots::lines(
        &out.join("fig7.svg"),
        "Fig. 7: linear response to a 10 mm step (Eq. 17, K_p = 585)",
        "time (s)",
        "position (mm)",
        &[Line {
            label: "linear model".into(),
            points: fig7,
            color: 1,
            steps: false,
            dashed: false,
        }],
        None,
        &vec![(10.0, "10 mm".into())],
        false,
    )?;
    plots::lines(
        &out.join("fig9.svg"),
        "Fig. 9: P 585 near steady state (10 mm step)",
        "time (s)",
        "position − target (µm)",
        &zoom("P 585", &traces.p585, 1, 3.0),
        Some((-10.0, 10.0)),
        &vec![(1.0, "+1 µm".into()), (-1.0, "−1 µm".into())],
        false,
    )?;
    Ok(())
}

/// Figs. 11 and 12: the nonlinear integral controller and its limit cycle.
fn nonlinear_integral(out: &Path, traces: &Traces) -> anyhow::Result<()> {
    let mut l11 = vec![];
    for (i, (ki, _, s)) in traces.nl_i.iter().enumerate() {
        let w: Vec<&Sample> = s.iter().collect();
        l11.push(Line {
            label: format!("K_i = {ki} (encoder)"),
            points: w
                .iter()
                .map(|x| (x.t_s, (x.x_meas_m - x.x_ref_m) * 1e6))
                .collect(),
            color: i,
            steps: true,
            dashed: false,
        });
    }
    plots::lines(
        &out.join("fig11.svg"),
        "Fig. 11: nonlinear integral controller, K_i = 0, 500, 1000, 1500",
        "time (s)",
        "reading − target (µm)",
        &l11,
        Some((-10.0, 10.0)),
        &vec![(0.0, String::new())],
        false,
    )?;
    plots::lines(
        &out.join("fig12.svg"),
        "Fig. 12: stick-slip limit cycle, nonlinear integral K_i = 1500",
        "time (s)",
        "position − target (µm)",
        &zoom("K_i = 1500", &traces.nl_i[3].2, 0, 20.0),
        Some((-5.0, 5.0)),
        &vec![],
        false,
    )?;
    Ok(())
}

/// Figs. 14-16: the nonlinear proportional controller, 1 µm steps and the hammer.
fn nl_p_micro_steps_and_hammer(out: &Path, traces: &Traces) -> anyhow::Result<()> {
    plots::lines(
        &out.join("fig14.svg"),
        "Fig. 14: nonlinear proportional 585 + 3000 V/m inside ±5 µm",
        "time (s)",
        "position − target (µm)",
        &zoom("NL-P", &traces.nl_p, 2, 3.0),
        Some((-10.0, 10.0)),
        &vec![(0.5, "+0.5 µm".into()), (-0.5, "−0.5 µm".into())],
        false,
    )?;
    let l15 = vec![
        Line {
            label: "target".into(),
            points: traces
                .micro_steps
                .iter()
                .map(|x| (x.t_s, x.x_ref_m * 1e6))
                .collect(),
            color: 3,
            steps: true,
            dashed: true,
        },
        Line {
            label: "true position".into(),
            points: traces
                .micro_steps
                .iter()
                .map(|x| (x.t_s, x.x_m * 1e6))
                .collect(),
            color: 2,
            steps: false,
            dashed: false,
        },
        Line {
            label: "encoder".into(),
            points: traces
                .micro_steps
                .iter()
                .map(|x| (x.t_s, x.x_meas_m * 1e6))
                .collect(),
            color: 0,
            steps: true,
            dashed: false,
        },
    ];
    plots::lines(
        &out.join("fig15.svg"),
        "Fig. 15: successive 1 µm steps, nonlinear proportional",
        "time (s)",
        "position (µm)",
        &l15,
        Some((-0.5, 9.0)),
        &vec![],
        false,
    )?;
    plots::lines(
        &out.join("fig16.svg"),
        "Fig. 16: three hammer blows (A·ΔP ≈ 40 N) at x_d = 0, nonlinear proportional",
        "time (s)",
        "position (µm)",
        &zoom("NL-P", &traces.hammer, 2, 6.0),
        Some((-10.0, 30.0)),
        &vec![(1.0, "+1 µm".into()), (-1.0, "−1 µm".into())],
        false,
    )?;

    Ok(())
}
