//! The quantisation check: what rounding to the firmware's representation changes on the run's
//! scenarios (metrics, constraints, threshold counts).

use ehatune_sim::prelude::Threshold;

use crate::eval::CandidateResult;
use crate::runfolder::{Change, Check};

/// Compares the tuned result `a` with the result `b` of the representation `name`.
pub fn compare(name: &str, a: &CandidateResult, b: &CandidateResult, res: f64) -> Check {
    let mut changes = vec![];
    let mut negligible = 0;
    let mut push = |m: &str, x: f64, y: f64| {
        if x.to_bits() != y.to_bits() {
            if (x - y).abs() <= 1e-6 * x.abs().max(y.abs()) {
                negligible += 1;
            } else {
                changes.push(Change {
                    metric: m.into(),
                    tuned: x,
                    exported: y,
                });
            }
        }
    };
    let counts = |m: f64| Threshold::new(m, res).max_counts.unwrap_or(i64::MAX) as f64;
    let (p, q) = (&a.controller, &b.controller);
    push(
        "switch threshold (counts)",
        counts(p.switch_threshold),
        counts(q.switch_threshold),
    );
    push(
        "leave threshold (counts)",
        counts(p.switch_threshold + p.hysteresis),
        counts(q.switch_threshold + q.hysteresis),
    );
    push(
        "integral threshold (counts)",
        counts(p.integral_threshold),
        counts(q.integral_threshold),
    );
    push("objective", a.objective, b.objective);
    push(
        "feasible",
        f64::from(u8::from(a.feasible)),
        f64::from(u8::from(b.feasible)),
    );
    if let (Some(a), Some(b)) = (a.aggregate(), b.aggregate()) {
        push("limit_cycle_rate", a.limit_cycle_rate, b.limit_cycle_rate);
        push("unsettled_rate", a.unsettled_rate, b.unsettled_rate);
        for (m, s) in a.metrics.by_name() {
            let (k, t) = (m.name(), b.stats_of(m));
            push(&format!("{k} (mean)"), s.mean, t.mean);
            push(&format!("{k} (worst)"), s.worst, t.worst);
        }
    }
    Check {
        representation: name.into(),
        changes,
        negligible,
    }
}
