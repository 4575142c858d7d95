//! The files `ehatune init` writes: a commented rig description with every key of its sections
//! at its default and unit (generated from [`super::schema::keys`], so it lists what the parser
//! reads), a tune and a fit experiment that include it, and a README.

use super::schema::{keys, KeyDoc};

/// Which rig `init` starts from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Template {
    /// A user's own EHA: the keys at ehatune's defaults, to be replaced by the nameplate and by
    /// what `fit` identifies.
    Rig,
    /// The paper's EHA itself (the reference case): the same values, described as such, and the
    /// main job's tuning set-up.
    Paper,
}

/// The name of the schema file written beside the experiments.
pub const SCHEMA_FILE: &str = "experiment.schema.json";

/// The files of a new experiment folder, as (file name, contents), in writing order.
pub fn files(template: Template, schema_json: &str) -> Vec<(&'static str, String)> {
    vec![
        ("rig.toml", rig(template)),
        ("fitted.toml", fitted()),
        ("tune.toml", tune(template)),
        ("fit.toml", fit(template)),
        ("README.md", readme(template)),
        (SCHEMA_FILE, schema_json.to_owned()),
    ]
}

/// Wraps `text` into `# ` comment lines of at most `width` characters.
fn comment(text: &str, width: usize) -> String {
    let mut out = String::new();
    let mut line = String::from("#");
    for word in text.split_whitespace() {
        if line.chars().count() + 1 + word.chars().count() > width && line != "#" {
            out.push_str(&line);
            out.push('\n');
            line = String::from("#");
        }
        line.push(' ');
        line.push_str(word);
    }
    if line != "#" {
        out.push_str(&line);
        out.push('\n');
    }
    out
}

/// One section of rig.toml: every key with its meaning, unit and default; a key with no default
/// (off unless given) is written commented out.
fn section(name: &str, intro: &str) -> String {
    let rows: Vec<KeyDoc> = keys(Some(name)).unwrap_or_default();
    let mut out = format!("\n[{name}]\n");
    out.push_str(&comment(intro, 96));
    let mut sub_tables: Vec<KeyDoc> = Vec::new();
    for r in rows {
        let short = &r.key[name.len() + 1..];
        // a nameplate describes the rig: a plant FMU (`plant.fmu`) is another experiment's choice
        if name == "plant" && short.starts_with("fmu") {
            continue;
        }
        if short.contains('.') {
            sub_tables.push(r);
            continue;
        }
        out.push_str(&comment(&r.meaning, 96));
        let unit = r
            .unit
            .as_deref()
            .map(|u| format!("  # {u}"))
            .unwrap_or_default();
        let allowed = r
            .allowed
            .as_deref()
            .map(|a| format!("  # one of {a}"))
            .unwrap_or_default();
        match &r.default {
            Some(d) => out.push_str(&format!("{short} = {d}{unit}{allowed}\n")),
            None => out.push_str(&format!("# {short} ={unit} (off unless given)\n")),
        }
    }
    // an optional sub-table (the friction's rail segment): its keys, commented out
    if let Some(first) = sub_tables.first() {
        let table = first.key.rsplit_once('.').map_or("", |(t, _)| t);
        out.push_str(&format!(
            "# [{table}]  (optional: friction that differs along the travel)\n"
        ));
        for r in &sub_tables {
            let short = r.key.rsplit_once('.').map_or(r.key.as_str(), |(_, k)| k);
            let unit = r
                .unit
                .as_deref()
                .map(|u| format!(" ({u})"))
                .unwrap_or_default();
            let _ = unit;
            out.push_str(&format!("# {short} = …  # {}\n", r.meaning));
        }
    }
    out
}

fn rig(template: Template) -> String {
    let mut out = format!("#:schema {SCHEMA_FILE}\n");
    match template {
        Template::Rig => {
            out.push_str(&comment(
                "The nameplate of your EHA. Every key is at ehatune's default (the reference \
                 rig: a 20 kg load, a 5.05e-4 m² cylinder, a 1 µm encoder, 1 kHz, ±10 V): replace \
                 what your data sheets give. What they do not say (the friction levels, the \
                 effective bulk modulus) is what `ehatune fit fit.toml` identifies from measured \
                 steps; its fitted.toml then goes into tune.toml's include list. \
                 `ehatune keys SECTION` lists these keys with their allowed values.",
                96,
            ));
            out.push_str("description = \"My EHA rig (edit rig.toml to describe it).\"\n");
        }
        Template::Paper => {
            out.push_str(&comment(
                "The paper's EHA (the reference case): a 20 kg load on a 5.05e-4 m² cylinder, a \
                 1 µm encoder, a 1 kHz position loop, ±10 V; friction as calibrated against the \
                 paper's experiments. Every key is written at that value with its unit.",
                96,
            ));
            out.push_str("description = \"The paper's EHA, every key at its default.\"\n");
        }
    }
    out.push_str(&section(
        "plant",
        "Motor/pump (G_V(s) from voltage to pump speed), oil, cylinder and load; SI units.",
    ));
    out.push_str(&section(
        "friction",
        "Friction between the load and its rails. `ehatune fit` identifies the levels.",
    ));
    out.push_str(&section(
        "encoder",
        "The position sensor the controller reads. Its noise is the reading's standard deviation \
         at standstill: measure it before a fit (a fit without it takes the noise for friction, \
         and says so).",
    ));
    let controller = section(
        "controller",
        "The controller running on the rig today: `ehatune tune` evaluates it as a baseline beside \
         the tuned one, and its sample time and delay are the firmware's.",
    );
    out.push_str(&match template {
        // the firmware writes whole counts of the rig's DAC: every episode applies them
        Template::Rig => controller.replace(
            "# dac_resolution_v =  # V (off unless given)",
            &format!(
                "dac_resolution_v = {:e}  # V: one count of the DAC of [export] below (full scale / \
                 (2^(dac_bits-1) - 1)); change both together",
                super::export::ExportConfig::default()
                    .dac_scale_v_per_count(ehatune_sim::params::PlantParams::default().u_max)
            ),
        ),
        Template::Paper => controller,
    });
    out.push_str(&section(
        "export",
        "The DAC the firmware writes the command to: `ehatune export` scales the firmware to it, \
         and its count is the controller's dac_resolution_v above (a set-up check warns when they \
         differ).",
    ));
    out.push_str(
        "\n# what `ehatune simulate rig.toml` runs: a 10 mm step at t = 0 (tune.toml draws its own)\n\
         [reference]\n\
         steps = [{ time_s = 0.0, size = 0.01 }]  # s, m\n",
    );
    out
}

/// The placeholder of what `ehatune fit fit.toml` writes (fit.toml's `write_fitted`): until
/// the first fit the tune runs on the nameplate's values.
fn fitted() -> String {
    comment(
        "What the fit identified: empty until `ehatune fit fit.toml` writes it here (fit.toml's \
         `write_fitted`). tune.toml includes it after rig.toml, so the fitted friction and bulk \
         modulus replace the nameplate's defaults and the ranges of its [scenarios.vary] \
         centre on them; a fit also records its intervals here ([fitted]).",
        96,
    )
}

/// The reference steps a tune of a rig asks for, from its travel, band and encoder: a long
/// move (10 mm, or a quarter of the travel if that is less), a tenth of it, a short move of
/// 50 µm (or 50 counts) and a small one of 5 counts (or 3 bands), each larger than twice the
/// band so that standing still never counts as settled; one each way for the long move, the
/// small one after 0.5 s (a step from rest on a settled load).
fn steps(travel_m: f64, band_m: f64, count_m: f64) -> Vec<(f64, f64)> {
    let long = (0.01f64).min(travel_m / 4.0);
    let short = (50e-6f64).max(50.0 * count_m);
    let small = (5.0 * count_m).max(3.0 * band_m);
    vec![
        (0.0, long),
        (0.0, -long),
        (0.0, long / 10.0),
        (0.0, short),
        (0.5, small),
    ]
}

fn tune(template: Template) -> String {
    let n = ehatune_sim::plant::Numerics::default();
    let m = ehatune_objectives::MetricsConfig::default();
    let enc = ehatune_sim::controller::EncoderParams::default();
    let (count, candidates, starts, iterations, duration) = match template {
        Template::Rig => (32, 256, 4, 60, 6.0),
        Template::Paper => (64, 512, 4, 120, 5.0),
    };
    let (gm, pm) = match template {
        Template::Rig => (6.0, 45.0),
        Template::Paper => (10.0, 60.0),
    };
    let steps = steps(n.travel_limit, m.band_m, enc.resolution);
    let step_list: Vec<String> = steps
        .iter()
        .map(|(t, x)| format!("  [{{ time_s = {t:?}, size = {x:e} }}],"))
        .collect();
    let mut out = format!("#:schema {SCHEMA_FILE}\n");
    out.push_str(&comment(
        "Tune the gain-scheduled position controller of the rig in rig.toml, on the plant that \
         fit.toml identifies (fitted.toml, written by `ehatune fit fit.toml`; until then the \
         nameplate's values). The scenario ranges are relative to those values, so a fit needs no \
         hand edit here. Run: `ehatune tune tune.toml`; then `ehatune verify` its run folder.",
        96,
    ));
    out.push_str(&format!(
        "include = [\"rig.toml\", \"fitted.toml\"]\n\
         description = \"Gain-scheduled controller for the rig: long, medium, short and small steps, ±20 % friction, bulk modulus and pump leakage, ±10 % load around the fitted (or nameplate) values; GM ≥ {gm} dB and PM ≥ {pm}° at every gain over that plant.\"\n\
         duration_s = {duration:?}   # s, each episode of the search\n\
         seed = 1\n\n\
         # the episodes that judge the result (the best's summaries, the re-ranking, the check \
         after the tune,\n\
         # verify) run on for a soak after them; its default comes from the slowest stick-slip \
         hunting the\n\
         # gains can produce (20-60 s): `ehatune keys metrics` says how\n\
         [metrics]\n\
         # soak_s = 30.0\n\n\
         [search]\n\
         design = \"sobol\"\n\
         candidates = {candidates}   # design points\n\
         optimizer = \"nelder-mead\"\n\
         starts = {starts}\n\
         iterations = {iterations}\n\
         rerank = {{ top = 8, scenarios = 128, polish = 64 }}   # the best 8, again on 128 fresh scenarios with the soak;\n\
         # if none meets [verify] there, up to 64 candidates around the winner on that soak (the polish)\n\n\
         # the free parameters of the scheduled controller and their ranges (SI)\n\
         [search.free]\n\
         kp = {{ low = 100.0, high = 5000.0, scale = \"log\" }}              # V/m, coarse gain\n\
         switched_gain = {{ low = 0.0, high = 5000.0 }}                       # V/m, added near the target\n\
         switch_threshold = {{ low = 2e-6, high = 2e-4, scale = \"log\" }}     # m\n\
         ki = {{ low = 0.0, high = 3000.0 }}                                  # V/(m·s), gated integral\n\
         integral_threshold = {{ low = 1e-6, high = 2e-5 }}                   # m, past where a sticky load stalls on the gains alone\n\n\
         [objective]\n\
         constraints = \"feasibility-first\"\n\
         terms = [\n  \
           {{ metric = \"settling_time_s\", stat = \"mean\", weight = 1.0 }},\n  \
           {{ metric = \"limit_cycle_rate\", weight = 3.0 }},\n  \
           {{ metric = \"unsettled_rate\", weight = 3.0 }},\n\
         ]\n\n\
         # at every gain the schedule can apply and every plant the scenarios draw; the paper asks\n\
         # 10 dB of its 20 kg rig, where a heavy load on soft oil leaves room only for gains too low\n\
         # to settle a sticky load without hunting: 6 dB and 45° are the common industrial floor\n\
         [analysis]\n\
         min_gain_margin_db = {gm:?}     # dB\n\
         min_phase_margin_deg = {pm:?}   # degrees\n\n\
         [scenarios]\n\
         count = {count}\n\n\
         # every scenario draws these; the margins must hold over the whole box. Steps: from the\n\
         # travel (numerics.travel_limit), the band (metrics.band_m) and an encoder count, each\n\
         # larger than twice the band. Ranges: `rel` around the value rig.toml / fitted.toml give;\n\
         # `{{ dist = \"uniform\", widen = 3.0, rel = 0.05 }}` would use the fit's intervals instead.\n\
         [scenarios.vary]\n\
         \"reference.steps\" = {{ dist = \"choice\", values = [\n{}\n] }}\n\
         \"friction.coulomb\" = {{ dist = \"uniform\", rel = 0.2 }}     # N\n\
         \"friction.static\" = {{ dist = \"uniform\", rel = 0.2 }}      # N\n\
         \"friction.viscous\" = {{ dist = \"uniform\", rel = 0.2 }}     # N·s/m\n\
         \"plant.bulk_modulus\" = {{ dist = \"uniform\", rel = 0.2 }}   # Pa\n\
         \"plant.mass\" = {{ dist = \"uniform\", rel = 0.1 }}           # kg\n\
         \"plant.cross_port_leakage\" = {{ dist = \"uniform\", rel = 0.2 }}   # m³/(s·Pa)\n\n\
         # `ehatune verify RUN_DIR`, and the check that ends every tune: the sign-off before\n\
         # flashing, on fresh scenarios held on for the soak\n\
         [verify]\n\
         settling_p90_s = {:?}   # s\n\
         limit_cycle_rate = 0.01\n\
         unsettled_rate = 0.01\n",
        step_list.join("\n"),
        duration,
    ));
    out
}

fn fit(template: Template) -> String {
    let _ = template;
    let mut out = format!("#:schema {SCHEMA_FILE}\n");
    out.push_str(&comment(
        "Identify what the nameplate does not say from responses measured on the rig: record a \
         few closed-loop steps with the controller of rig.toml and save each as a CSV with the \
         columns t_s, x_ref_m, x_meas_m (optionally u_v, f_dis_n, q_dis_m3_s), SI units, one row \
         per controller sample. Put them under data/ and list them below (a trace recorded with \
         another controller says so with `set`). Run: `ehatune fit fit.toml`; it writes \
         fitted.toml in its run folder.",
        96,
    ));
    out.push_str(
        "include = [\"rig.toml\"]\n\
         description = \"Fit friction, effective bulk modulus, drive lag and pump leakage of the rig to measured steps.\"\n\
         seed = 1\n\n\
         [fit]\n\
         traces = [\n  \
           { csv = \"data/step-10mm.csv\" },\n  \
           { csv = \"data/step-20um.csv\" },\n\
         ]\n\
         # a trace kept out of the fit to check it on\n\
         holdout = [{ csv = \"data/step-5mm.csv\" }]\n\
         # where the fit also writes fitted.toml: beside tune.toml, which includes it\n\
         write_fitted = \"fitted.toml\"\n\n\
         # what the fit may change, with its range (SI)\n\
         [fit.free]\n\
         \"friction.coulomb\" = { low = 2.0, high = 60.0 }                     # N\n\
         \"friction.static\" = { low = 5.0, high = 120.0 }                     # N\n\
         \"friction.viscous\" = { low = 100.0, high = 5000.0, scale = \"log\" }  # N·s/m\n\
         \"plant.bulk_modulus\" = { low = 5e7, high = 1e9, scale = \"log\" }     # Pa\n\
         # the drive's lag in whole controller samples (a drive or fieldbus delay the nameplate\n\
         # rarely gives; it replays closed loop only, an open-loop trace cannot tell it)\n\
         \"plant.lag_samples\" = { low = 0, high = 8 }                        # samples\n\
         # the pump's leakage from port to port (not on a nameplate; a worn pump leaks more, and\n\
         # a P controller then stops short of its target by the error that drives the leak)\n\
         \"plant.cross_port_leakage\" = { low = 1e-14, high = 1e-11, scale = \"log\" }  # m³/(s·Pa)\n\n\
         # the 95 % intervals: a bootstrap of 16 refits to the traces re-recorded from the fit\n\
         [fit.intervals]\n\
         replicates = 16\n\
         confidence = 0.95\n\n\
         # a friction fit has valleys: with 256 points and 4 starts the truth scored a lower\n\
         # loss than the fit on 7 of 20 rigs (the search stopped short), with this budget on 3\n\
         [search]\n\
         design = \"sobol\"\n\
         candidates = 1024\n\
         optimizer = \"nelder-mead\"\n\
         starts = 8\n\
         iterations = 200\n",
    );
    out
}

fn readme(template: Template) -> String {
    let what = match template {
        Template::Rig => "your EHA rig",
        Template::Paper => "the paper's EHA (the reference case)",
    };
    format!(
        "# Experiments for {what}\n\n\
         Written by `ehatune init`. The files:\n\n\
         - `rig.toml`: the rig (plant, friction, encoder, the controller it runs today), every key \
         at its default with its unit. Edit it first. `ehatune keys plant` (or any section) lists \
         the keys, their units and allowed values.\n\
         - `tune.toml`: tunes the gain-scheduled controller on that rig under uncertainty.\n\
         - `fit.toml`: identifies friction and bulk modulus from steps measured on the rig \
         (CSV files under `data/`; the columns are in the file's comments).\n\
         - `{SCHEMA_FILE}`: the format, for editors (taplo / Even Better TOML read the `#:schema` \
         first line and complete and check keys).\n\n\
         ## Steps\n\n\
         ```sh\n\
         ehatune analyze rig.toml            # margins and static errors of today's controller\n\
         ehatune simulate rig.toml           # one 10 mm step with it\n\
         ehatune fit fit.toml                # once data/ holds measured steps\n\
         ehatune tune tune.toml              # the tuned gains, a report and the firmware\n\
         ehatune verify results/tune/<run>   # sign-off before flashing\n\
         ```\n\n\
         Results go to `results/<experiment>/<UTC time>/` under the folder you run from.\n"
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rig_lists_every_plant_key_once() {
        let text = rig(Template::Rig);
        // (but the FMU that may stand in for the plant: not a nameplate value)
        for k in keys(Some("plant")).unwrap_or_default() {
            let short = &k.key["plant.".len()..];
            if short.starts_with("fmu") {
                assert!(!text.contains("fmu"), "{text}");
                continue;
            }
            let n = text
                .lines()
                .filter(|l| {
                    l.trim_start_matches("# ")
                        .starts_with(&format!("{short} ="))
                })
                .count();
            assert_eq!(n, 1, "{short} in\n{text}");
        }
    }

    #[test]
    fn comments_wrap_and_keep_every_word() {
        let c = comment("a b c d e f g h", 6);
        assert!(c.lines().all(|l| l.chars().count() <= 6), "{c}");
        assert_eq!(
            c.replace("# ", " ")
                .split_whitespace()
                .collect::<Vec<_>>()
                .len(),
            8
        );
    }

    #[test]
    fn steps_are_sized_from_travel_band_and_encoder_and_exceed_twice_the_band() {
        let s = steps(0.17, 1e-6, 1e-6);
        assert_eq!(s[0], (0.0, 0.01));
        assert!(s.iter().all(|(_, x)| x.abs() > 2e-6), "{s:?}");
        let short_rig = steps(0.02, 1e-6, 5e-6);
        assert_eq!(short_rig[0].1, 0.005, "a quarter of a 20 mm travel");
        assert_eq!(short_rig[4].1, 2.5e-5, "5 counts of a 5 µm encoder");
    }
}
