//! Unit tests of the front's arithmetic: dominance, the curve, the knee, the levels' order.

use super::*;

const QS: [FrontQuantity; 2] = [FrontQuantity::Objective, FrontQuantity::GainMarginDb];

#[test]
fn non_dominated_keeps_the_trade_off_and_drops_the_rest() {
    // (objective, GM): lower objective and higher GM are better
    let pts = vec![
        vec![1.0, 4.0],  // front
        vec![1.5, 8.0],  // front
        vec![1.6, 7.0],  // dominated by [1.5, 8]
        vec![3.0, 12.0], // front
        vec![1.5, 8.0],  // a copy of 1: dropped
        vec![3.0, 11.0], // dominated
    ];
    assert_eq!(non_dominated(&pts, &QS), vec![0, 1, 3]);
    // a quantity minimised the other way round
    let effort = [FrontQuantity::Objective, FrontQuantity::Effort];
    assert_eq!(
        non_dominated(&[vec![1.0, 2.0], vec![2.0, 1.0], vec![2.0, 3.0]], &effort),
        vec![0, 1]
    );
}

#[test]
fn the_curve_of_a_limit_keeps_what_less_of_it_cannot_beat() {
    let p = |row: usize, objective: f64, effort: f64| FrontPoint {
        row,
        quantities: vec![objective, effort],
    };
    // by the effort ascending: more effort buys a lower objective, or it is dropped
    let pts = [
        p(0, 5.0, 1.0),
        p(1, 3.0, 2.0),
        p(2, 4.0, 3.0),
        p(3, 1.0, 4.0),
    ];
    let c = curve(&pts, FrontQuantity::Effort);
    assert_eq!(c.iter().map(|c| c.0).collect::<Vec<_>>(), vec![0, 1, 3]);
    // a margin the other way round: more margin for a higher objective
    let pts = [
        p(0, 1.0, 4.0),
        p(1, 3.0, 6.0),
        p(2, 2.0, 8.0),
        p(3, 5.0, 10.0),
    ];
    let c = curve(&pts, FrontQuantity::GainMarginDb);
    assert_eq!(c.iter().map(|c| c.0).collect::<Vec<_>>(), vec![0, 2, 3]);
    // what relaxing a limit by 10/20/40 % buys, and whether it binds
    let pts = [p(0, 5.0, 1.0), p(1, 3.0, 2.0), p(3, 1.0, 4.0)];
    let (relaxed, binding) = price(&pts, FrontQuantity::Effort, Some(2.0));
    assert!(binding);
    for (r, level) in relaxed.iter().zip([2.2, 2.4, 2.8]) {
        assert!((r.level - level).abs() < 1e-12 && r.row == Some(1), "{r:?}");
    }
    let (_, binding) = price(&pts, FrontQuantity::Effort, Some(4.0));
    assert!(!binding);
}

#[test]
fn the_knee_is_the_corner_of_the_front() {
    let xy = [
        (4.0, 0.4),
        (6.0, 0.45),
        (8.0, 0.5),
        (10.0, 2.0),
        (12.0, 6.0),
    ];
    // the chord runs from (4, 0.4) to (12, 6): the flat part ends at 8 dB
    assert_eq!(knee(&xy), Some(2));
    assert_eq!(knee(&xy[..2]), None);
}

#[test]
fn levels_run_down_from_the_constraint_then_up() {
    let gm = FrontQuantity::GainMarginDb;
    let (down, up) = order(&[4.0, 14.0, 6.0, 10.0, 8.0, 12.0, 10.0], Some(10.0), gm);
    assert_eq!(down, vec![10.0, 8.0, 6.0, 4.0]);
    assert_eq!(up, vec![12.0, 14.0]);
    let (down, up) = order(&[6.0, 4.0], None, gm);
    assert!(down.is_empty());
    assert_eq!(up, vec![4.0, 6.0]);
    // a limit (peak ΔP) relaxes upwards and tightens downwards
    let dp = FrontQuantity::PeakDp;
    let (relax, tighten) = order(&[1e6, 4e6, 2e6, 3e6], Some(2e6), dp);
    assert_eq!(relax, vec![2e6, 3e6, 4e6]);
    assert_eq!(tighten, vec![1e6]);
    // without a limit of the experiment's own, from the loosest to the tightest
    let (relax, tighten) = order(&[1e6, 3e6, 2e6], None, dp);
    assert!(relax.is_empty());
    assert_eq!(tighten, vec![3e6, 2e6, 1e6]);
}
