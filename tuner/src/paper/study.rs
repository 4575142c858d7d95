//! The hammer row studied: the experiment over blow shapes and friction levels, its plot and
//! its section of the report.

use std::fmt::Write as _;
use std::path::Path;

use serde::Serialize;

use crate::plots;
use crate::reference::{joined, Blow, Runner};

/// One blow shape and friction level of the hammer study.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HammerCase {
    /// Half-sine input force peak, N.
    pub input_peak_n: f64,
    /// Half-sine duration, s.
    pub input_duration_s: f64,
    /// Factor on the static and Coulomb friction levels.
    pub friction_scale: f64,
    /// The three blows.
    pub blows: Vec<Blow>,
}

/// Blow input shapes of the hammer study: (peak N, duration s).
pub const HAMMER_SHAPES: [(f64, f64); 9] = [
    (40.0, 0.010),
    (100.0, 0.003),
    (150.0, 0.003),
    (150.0, 0.002),
    (200.0, 0.002),
    (300.0, 0.002),
    (300.0, 0.001),
    (400.0, 0.001),
    (600.0, 0.001),
];

/// Runs the hammer experiment for every blow shape of [`HAMMER_SHAPES`] at 0.8, 1 and 1.2
/// times the static and Coulomb friction levels (blow times as in the file).
pub fn hammer_study(r: &Runner) -> anyhow::Result<Vec<HammerCase>> {
    let e = r.load("hammer.toml", &[])?;
    let times = e.event_times();
    let (fs, fc) = (e.config.friction.static_level, e.config.friction.coulomb);
    let mut out = vec![];
    for scale in [0.8, 1.0, 1.2] {
        for (peak, dur) in HAMMER_SHAPES {
            let imp: Vec<String> = times
                .iter()
                .map(|t| format!("{{ time_s = {t}, peak = {peak}, duration_s = {dur} }}"))
                .collect();
            let sets = [
                format!("disturbance.force.impulses=[{}]", imp.join(", ")),
                format!("friction.static={}", fs * scale),
                format!("friction.coulomb={}", fc * scale),
            ];
            let sets: Vec<&str> = sets.iter().map(String::as_str).collect();
            let (blows, _) = r.hammer(&sets)?;
            out.push(HammerCase {
                input_peak_n: peak,
                input_duration_s: dur,
                friction_scale: scale,
                blows,
            });
        }
    }
    Ok(out)
}

/// Draws `hammer-study.svg` and appends the report's hammer section to `md`.
pub fn report(out: &Path, hammer_study: &[HammerCase], md: &mut String) -> anyhow::Result<()> {
    let series: Vec<plots::PointSeries> = [0.8, 1.0, 1.2]
        .iter()
        .enumerate()
        .map(|(i, scale)| {
            let pts = hammer_study
                .iter()
                .filter(|c| c.friction_scale == *scale)
                .flat_map(|c| c.blows.iter())
                .map(|b| (b.peak_hydraulic_force_n, b.recovery_s.unwrap_or(2.0)))
                .collect();
            (format!("friction × {scale}"), pts, i + 1)
        })
        .collect();
    plots::points(
        &out.join("hammer-study.svg"),
        "Hammer blows: recovery against the measured hydraulic force",
        "peak A·ΔP during the blow (N)",
        "back within 1 µm after (s)",
        &series,
        &[("paper, Fig. 16 (≈ 40 N, ≈ 1 s)".into(), (40.0, 1.0), 0)],
        Some((0.5, 1.5, "tolerance 0.5-1.5 s".into())),
        true,
    )?;
    let near: Vec<&Blow> = hammer_study
        .iter()
        .flat_map(|c| c.blows.iter())
        .filter(|b| (30.0..=50.0).contains(&b.peak_hydraulic_force_n))
        .collect();
    let all_blows: Vec<&Blow> = hammer_study.iter().flat_map(|c| c.blows.iter()).collect();
    let longest = |v: &[&Blow]| {
        let never = v.iter().filter(|b| b.recovery_s.is_none()).count();
        let t = v.iter().filter_map(|b| b.recovery_s).fold(0.0, f64::max);
        if never == 0 {
            format!("{t:.3} s")
        } else {
            format!("{t:.3} s among the recovered, {never} never back")
        }
    };

    let _ = writeln!(md, "\n## The hammer row (Fig. 16)\n");
    let literal = hammer_study
        .iter()
        .find(|c| c.input_peak_n == 40.0 && c.friction_scale == 1.0)
        .map_or_else(String::new, |c| {
            format!(
                "A·ΔP peaks of {} N and moves the load {} µm",
                joined(&c.blows, |b| format!("{:.0}", b.peak_hydraulic_force_n)),
                joined(&c.blows, |b| format!("{:.0}", b.peak_displacement_m * 1e6))
            )
        });
    let in_band = all_blows
        .iter()
        .filter(|b| b.recovery_s.is_some_and(|t| (0.5..=1.5).contains(&t)))
        .count();
    let _ = writeln!(md, "The paper calculated its \"≈ 40 N\" from the actuator area and the differential pressure during the impulse, i.e. the peak of A·ΔP; `hammer.toml` sizes its blows (200 N half-sines over 2 ms) so that A·ΔP peaks near 40 N (a 40 N, 10 ms input pulse gives {literal}). To show that the miss does not hang on that choice, the same experiment ran with {} blow shapes (input peak 40-600 N, 1-10 ms) at 0.8, 1 and 1.2 × the static and Coulomb friction: {} blows, of which {} had A·ΔP peaks of 30-50 N. Longest recovery within 1 µm: {} over those, {} over all; {} of {} blows took 0.5-1.5 s (paper ≈ 1 s).\n\nWhy: recovery depends on where the rebound leaves the load. The oil column (2βA²/V0 ≈ 1.76 N/µm) throws the load back within ≈ 10 ms and friction stops it within roughly ± (sliding friction)/1.76 N/µm ≈ ± 6-13 µm of the target. Inside ±5 µm the 3585 V/m gain breaks it free in well under 0.1 s; at 5 µm or more the 585 V/m gain builds force slowly (≈ 50 N/s at 5 µm), so the few slow recoveries are blows that leave the load stuck just outside the switched zone. The paper's ≈ 1 s after each of three blows would need that every time.\n", HAMMER_SHAPES.len(), all_blows.len(), near.len(), longest(&near), longest(&all_blows), in_band, all_blows.len());
    let _ = writeln!(md, "![hammer-study.svg](hammer-study.svg)\n\n*Every blow of the study: recovery against the measured A·ΔP peak (unrecovered drawn at 2 s).*\n");
    let _ = writeln!(
        md,
        "| input blow | friction × 0.8 | friction × 1 | friction × 1.2 |\n|---|---|---|---|"
    );
    for (peak, dur) in HAMMER_SHAPES {
        let mut cells = vec![format!("{peak:.0} N, {:.0} ms", dur * 1e3)];
        for scale in [0.8, 1.0, 1.2] {
            let case = hammer_study.iter().find(|c| {
                c.input_peak_n == peak && c.input_duration_s == dur && c.friction_scale == scale
            });
            cells.push(case.map_or_else(String::new, |c| {
                format!(
                    "A·ΔP {} N; back after {} s",
                    joined(&c.blows, |b| format!("{:.0}", b.peak_hydraulic_force_n)),
                    joined(&c.blows, |b| b
                        .recovery_s
                        .map_or("never".into(), |t| format!("{t:.2}")))
                )
            }));
        }
        let _ = writeln!(md, "| {} |", cells.join(" | "));
    }
    Ok(())
}
