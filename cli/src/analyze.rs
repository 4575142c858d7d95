//! `ehatune analyze`.

use clap::Args as ClapArgs;

use super::args::ExperimentArgs;
use super::output::opt;
use ehatune_tuner::analysis::robust::{describe_at, describe_sides, RobustMargins};
use ehatune_tuner::analysis::{meets, Analysis, AnalysisConfig};

/// Arguments of `analyze`.
#[derive(Debug, ClapArgs)]
pub struct Args {
    /// The experiment.
    #[command(flatten)]
    exp: ExperimentArgs,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
}

/// Runs `analyze`.
pub fn exec(args: Args) -> anyhow::Result<()> {
    let a = ehatune_tuner::ops::analyze(&args.exp.source())?;
    if args.json {
        say!("{}", serde_json::to_string_pretty(&a)?);
    } else {
        print_analysis(&a);
    }
    Ok(())
}

fn print_analysis(a: &Analysis) {
    say!("linear analysis of `{}`", a.experiment);
    let h = &a.hydraulics;
    say!(
        "  hydraulics: κ_h = {:.1} m/m³, ω_nh = {:.1} rad/s, ζ_h = {:.4}, oil-column stiffness {:.3} N/µm",
        h.kappa_h,
        h.omega_nh_rad_s,
        h.zeta_h,
        a.hydraulic_stiffness_n_per_m * 1e-6
    );
    say!();
    say!(
        "  {:>10} {:>12} | {:>9} {:>9} {:>10} {:>10} | {:>9} {:>9} | ok",
        "K_p V/m",
        "K_i V/(m·s)",
        "GM dB",
        "PM °",
        "ω_gc r/s",
        "ω_pc r/s",
        "GM(z) dB",
        "PM(z) °"
    );
    for r in &a.regions {
        let c = &r.continuous;
        let s = &r.sampled;
        say!(
            "  {:>10.1} {:>12.1} | {:>9} {:>9} {:>10} {:>10} | {:>9} {:>9} | {}",
            r.gain_v_per_m,
            r.integral_gain_v_per_m_s,
            opt(c.gain_margin_db, 1.0, "", 2),
            opt(c.phase_margin_deg, 1.0, "", 2),
            opt(c.gain_crossover_rad_s, 1.0, "", 2),
            opt(c.phase_crossover_rad_s, 1.0, "", 1),
            opt(s.gain_margin_db, 1.0, "", 2),
            opt(s.phase_margin_deg, 1.0, "", 2),
            if r.meets_constraints { "yes" } else { "NO" }
        );
    }
    say!();
    say!(
        "  {:>10} {:>12} | {:>9} {:>9} {:>10} | {:>9} {:>9} {:>10} | stable",
        "disk (σ=0)",
        "",
        "DGM dB",
        "DPM °",
        "α",
        "DGM(z) dB",
        "DPM(z) °",
        "α(z)"
    );
    for r in &a.regions {
        let (c, s) = (&r.continuous, &r.sampled);
        let yes = |m: &ehatune_sim::linear::Margins| match m.stable {
            Some(true) => "yes",
            Some(false) => "NO",
            None => "?",
        };
        say!(
            "  {:>10.1} {:>12.1} | {:>9} {:>9.2} {:>10.4} | {:>9} {:>9.2} {:>10.4} | {} / {}(z)",
            r.gain_v_per_m,
            r.integral_gain_v_per_m_s,
            opt(c.disk_gain_margin_db, 1.0, "", 2),
            c.disk_phase_margin_deg,
            c.disk_margin,
            opt(s.disk_gain_margin_db, 1.0, "", 2),
            s.disk_phase_margin_deg,
            s.disk_margin,
            yes(c),
            yes(s)
        );
    }
    for r in &a.regions {
        for (m, loop_) in [(&r.continuous, "continuous"), (&r.sampled, "sampled")] {
            if m.gain_crossovers > 1 {
                say!(
                    "  K_p {:.1}: |L| crosses 1 {} times in the {loop_} loop (a resonance lifts it \
                     again); the PM shown is the smallest, at {}",
                    r.gain_v_per_m,
                    m.gain_crossovers,
                    opt(m.gain_crossover_rad_s, 1.0, "rad/s", 1)
                );
            }
        }
    }
    if let Some(r) = &a.robust {
        print_robust(r, &a.constraints);
    }
    let cfg = &a.constraints;
    let disk = [
        cfg.min_disk_gain_margin_db
            .map(|v| format!(", disk GM ≥ {v} dB")),
        cfg.min_disk_phase_margin_deg
            .map(|v| format!(", disk PM ≥ {v}°")),
    ];
    say!(
        "  constraints ({} loop{}): stable, GM ≥ {} dB, PM ≥ {}°{} — {}",
        cfg.margin_model.label(),
        if a.robust.is_some() {
            ", every plant of the box"
        } else {
            ""
        },
        cfg.min_gain_margin_db,
        cfg.min_phase_margin_deg,
        disk.into_iter().flatten().collect::<String>(),
        if a.margins_ok { "met" } else { "NOT met" }
    );
    say!();
    say!(
        "  static error: {:.4} µm per 1e-7 m³/s flow step, {:.4} µm per 1000 N force step",
        a.ess_per_unit_flow_m_per_m3_s * 1e-7 * 1e6,
        a.ess_per_unit_force_m_per_n * 1e3 * 1e6
    );
    let s = &a.linear_step;
    say!(
        "  linear {:.4} mm step: rise (10-90 %) {}, settling (2 %) {}, overshoot {:.3} %",
        a.linear_step_size_m * 1e3,
        opt(s.rise_time_s, 1.0, "s", 3),
        opt(s.settling_time_s, 1.0, "s", 3),
        s.overshoot_pct
    );
}

fn print_robust(r: &RobustMargins, cfg: &AnalysisConfig) {
    say!();
    say!(
        "  over the uncertain plant ({}), {} loop, {} plants per region:",
        describe_sides(&r.parameters),
        r.margin_model.label(),
        r.plants_evaluated
    );
    for (g, m) in r.regions.iter().zip(r.per_region()) {
        let ok = meets(cfg, &m);
        say!(
            "  {:>10.1} {:>12.1} | worst GM {:>9} at {}",
            g.gain_v_per_m,
            g.integral_gain_v_per_m_s,
            opt(g.worst_gain_margin.value, 1.0, "dB", 2),
            describe_at(&g.worst_gain_margin.at)
        );
        say!(
            "  {:>10} {:>12} | worst PM {:>9} at {} | {}",
            "",
            "",
            opt(g.worst_phase_margin.value, 1.0, "°", 2),
            describe_at(&g.worst_phase_margin.at),
            if ok { "yes" } else { "NO" }
        );
        say!(
            "  {:>10} {:>12} | worst disk GM {} at {}, disk PM {} at {}",
            "",
            "",
            opt(g.worst_disk_gain_margin.value, 1.0, "dB", 2),
            describe_at(&g.worst_disk_gain_margin.at),
            opt(g.worst_disk_phase_margin.value, 1.0, "°", 2),
            describe_at(&g.worst_disk_phase_margin.at),
        );
        if g.max_gain_crossovers > 1 {
            say!(
                "  {:>10} {:>12} | |L| crosses 1 up to {} times (a resonance lifts it through 1 \
                 again): the worst PM is the smallest over those crossings",
                "",
                "",
                g.max_gain_crossovers
            );
        }
        match &g.unstable_at {
            None => say!("  {:>10} {:>12} | stable at every plant evaluated", "", ""),
            Some(at) => say!(
                "  {:>10} {:>12} | UNSTABLE closed loop at {}",
                "",
                "",
                describe_at(at)
            ),
        }
    }
}
