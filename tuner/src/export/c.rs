//! The C99 export: `ehatune_controller.h` and `.c` from the templates beside this file
//! (`@NAME@` placeholders, filled in one pass).

use super::fixed::Fixed;
use super::values::ExportValues;
use crate::analysis::robust::short;

/// Fills `@NAME@` placeholders of `template` in one pass (a value is never re-scanned);
/// unknown names stay as they are.
fn fill(template: &str, values: &[(&str, String)]) -> String {
    let mut out = String::with_capacity(template.len() + 512);
    let mut rest = template;
    while let Some(i) = rest.find('@') {
        out.push_str(&rest[..i]);
        let after = &rest[i + 1..];
        let name_len = after
            .find(|c: char| !(c.is_ascii_uppercase() || c == '_'))
            .unwrap_or(after.len());
        let value = (after[name_len..].starts_with('@'))
            .then(|| values.iter().find(|(k, _)| *k == &after[..name_len]))
            .flatten();
        match value {
            Some((_, v)) => {
                out.push_str(v);
                rest = &after[name_len + 1..];
            }
            None => {
                out.push('@');
                rest = after;
            }
        }
    }
    out.push_str(rest);
    out
}

/// C literal of a double that parses back to exactly the same value.
pub(crate) fn lit(x: f64) -> String {
    if x.is_infinite() {
        if x > 0.0 {
            "HUGE_VAL".into()
        } else {
            "(-HUGE_VAL)".into()
        }
    } else {
        format!("{x:?}")
    }
}

/// The fixed-point section of the header (or its absence).
fn fixed_section(fixed: Option<&Fixed>) -> String {
    match fixed {
        Some(x) => format!(
            "\n/* fixed point: Q{q} */\n#define EHATUNE_HAS_FIXED 1\n#define EHATUNE_Q {q}\n#define EHATUNE_ONE_Q ((int64_t)1 << EHATUNE_Q)\n#define EHATUNE_KP_Q ((int64_t){kp})\n#define EHATUNE_KS_Q ((int64_t){ks})\n#define EHATUNE_KI_Q ((int64_t){ki})\n#define EHATUNE_SWITCH_THRESHOLD_COUNTS_Q ((int64_t){st})\n#define EHATUNE_BLEND_COUNTS_Q ((int64_t){bl})\n#define EHATUNE_INTEGRAL_LIMIT_COUNTS ((int64_t){il})\n#define EHATUNE_HAS_BLEND {hb}\n",
            q = x.q,
            kp = x.kp_q,
            ks = x.ks_q,
            ki = x.ki_q,
            st = x.switch_threshold_counts_q,
            bl = x.blend_counts_q,
            il = x.integral_limit_counts,
            hb = i32::from(x.blend_counts_q > 0)
        ),
        None => "\n#define EHATUNE_HAS_FIXED 0\n".to_owned(),
    }
}

/// `text` made safe inside a C comment and a string literal: printable ASCII only (anything
/// else `?`), no `*/` that would end the comment, no `"` or `\\` that would end or escape
/// the literal.
pub fn comment_text(text: &str) -> String {
    let ascii: String = text
        .chars()
        .map(|c| match c {
            ' '..='~' if c != '"' && c != '\\' => c,
            _ => '?',
        })
        .collect();
    ascii.replace("*/", "*?")
}

/// `ehatune_controller.h`.
pub fn header(v: &ExportValues, fixed: Option<&Fixed>) -> String {
    let s = &v.si;
    let f = &v.firmware;
    let lim = match s.anti_windup_v {
        Some(a) if s.ki_v_per_m_s > 0.0 => a / s.ki_v_per_m_s,
        _ => f64::INFINITY,
    };
    let values = [
        ("EXP", comment_text(&v.experiment)),
        ("SHA", comment_text(&v.experiment_sha256)),
        ("RUN", comment_text(&v.run_id)),
        ("CAND", v.candidate.to_string()),
        ("SCHEMA", v.schema_version.to_string()),
        ("SUM", v.checksum.clone()),
        ("TS", lit(s.sample_time_s)),
        (
            "DELAY",
            match s.delay_samples {
                0 => "at once, held until the next sample".to_owned(),
                1 => "from the next sample on (one-sample delay)".to_owned(),
                n => format!("{n} samples later (a delay of {n} samples)"),
            },
        ),
        ("DS", s.delay_samples.to_string()),
        ("KP", lit(s.kp_v_per_m)),
        ("KS", lit(s.switched_gain_v_per_m)),
        ("ST", lit(s.switch_threshold_m)),
        ("HY", lit(s.hysteresis_m)),
        ("BL", lit(s.blend_m)),
        ("KI", lit(s.ki_v_per_m_s)),
        ("IT", lit(s.integral_threshold_m)),
        ("LIM", lit(lim)),
        ("UMAX", lit(s.u_max_v)),
        ("RES", lit(s.encoder_resolution_m)),
        ("DAC", lit(s.dac_scale_v_per_count)),
        ("KPD", lit(f.kp_dac_per_count)),
        ("KSD", lit(f.switched_gain_dac_per_count)),
        ("SMC", f.switch_max_counts.to_string()),
        ("LMC", f.leave_max_counts.to_string()),
        ("BLC", lit(f.blend_counts)),
        ("IMC", f.integral_max_counts.to_string()),
        ("KID", lit(f.ki_dac_per_count_sample)),
        ("UMD", f.u_max_dac.to_string()),
        ("FIXED", fixed_section(fixed)),
        ("MARGINS", margins_text(v)),
    ];
    fill(include_str!("controller.h.in"), &values)
}

/// `ehatune_controller.c`.
pub fn source(v: &ExportValues, fixed: Option<&Fixed>) -> String {
    let values = [
        ("EXPERIMENT", comment_text(&v.experiment)),
        ("RUN", comment_text(&v.run_id)),
        ("CHECKSUM", v.checksum.clone()),
        (
            "Q",
            fixed.map(|f| f.q.to_string()).unwrap_or_else(|| "n".into()),
        ),
    ];
    fill(include_str!("controller.c.in"), &values)
}

/// The header's margin lines: in the comment, and as defines a build can assert on.
fn margins_text(v: &ExportValues) -> String {
    let Some(m) = &v.margins else {
        return String::new();
    };
    let at = |a: &std::collections::BTreeMap<String, f64>| {
        if a.is_empty() {
            "the nominal plant".to_owned()
        } else {
            a.iter()
                .map(|(k, x)| format!("{k} = {}", short(*x)))
                .collect::<Vec<_>>()
                .join(", ")
        }
    };
    let num = |x: Option<f64>| x.map_or("HUGE_VAL".to_owned(), lit);
    format!(
        "/* Margins ({} loop), the worst over the schedule and the uncertain plant:\n * gain margin {} dB at {}; phase margin {} deg at {}\n * (required: {} dB, {} deg). */\n#define EHATUNE_MIN_GAIN_MARGIN_DB {}\n#define EHATUNE_MIN_PHASE_MARGIN_DEG {}\n",
        m.margin_model,
        m.min_gain_margin_db.map_or("inf".into(), |x| format!("{x:.2}")),
        at(&m.min_gain_margin_at),
        m.min_phase_margin_deg.map_or("none".into(), |x| format!("{x:.2}")),
        at(&m.min_phase_margin_at),
        m.required_gain_margin_db,
        m.required_phase_margin_deg,
        num(m.min_gain_margin_db),
        num(m.min_phase_margin_deg),
    )
}

#[cfg(test)]
mod tests {
    #[test]
    fn names_cannot_end_the_comment_or_the_string_they_are_pasted_into() {
        let t = super::comment_text("x */\n#define ehatune_injected 1 \"q\" \\ µ");
        assert!(
            !t.contains("*/") && !t.contains('\n') && !t.contains('"'),
            "{t}"
        );
        assert!(!t.contains('\\') && t.is_ascii(), "{t}");
        assert_eq!(super::comment_text("main-job_2.v1"), "main-job_2.v1");
    }
}
