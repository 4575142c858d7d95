//! Unit tests of the export.
use super::*;
use c::lit;
use ehatune_sim::prelude::ControllerKind;

#[test]
fn json_round_trip_gives_the_same_controller() {
    let c = ControllerConfig {
        kind: ControllerKind::Scheduled,
        kp: 1234.567,
        ki: 987.6,
        anti_windup: Some(0.75),
        hysteresis: 1.5e-6,
        ..Default::default()
    };
    let v = ExportValues::new(&c, 10.0, 1e-6, 10.0 / 32767.0);
    let back: ExportValues = serde_json::from_str(&serde_json::to_string(&v).unwrap()).unwrap();
    assert!(back.verify());
    assert_eq!(back.controller(), c);
    let mut tampered = back.clone();
    tampered.si.kp_v_per_m += 1.0;
    assert!(!tampered.verify());
}

#[test]
fn firmware_units_and_literals() {
    let c = ControllerConfig {
        kind: ControllerKind::NlP,
        ..Default::default()
    };
    let v = ExportValues::new(&c, 10.0, 1e-6, 1e-3);
    assert_eq!(v.firmware.switch_max_counts, 4);
    assert!((v.firmware.kp_dac_per_count - 0.585).abs() < 1e-12);
    assert_eq!(lit(585.0), "585.0");
    assert_eq!(lit(5e-6).parse::<f64>().unwrap(), 5e-6);
    let f = Fixed::new(&v).unwrap();
    assert!(f.q >= 8 && f.q <= 24);
}

#[test]
fn fixed_point_refuses_what_would_overflow() {
    let c = ControllerConfig {
        kp: 1e9,
        ..Default::default()
    };
    let v = ExportValues::new(&c, 10.0, 1e-6, 1e-9);
    let e = Fixed::new(&v).unwrap_err();
    assert!(e.message.contains("fractional bits"), "{e}");
    let Some(Remedy::DacScaleAtLeast { v_per_count, .. }) = e.remedy else {
        panic!("no scale named: {e}")
    };
    assert!(Fixed::new(&ExportValues::new(&c, 10.0, 1e-6, v_per_count * 1.01)).is_ok());
}

#[test]
fn fixed_point_refuses_a_gain_that_rounds_to_zero_and_names_the_scale_that_works() {
    let c = ControllerConfig {
        kp: 585.0,
        ki: 1e-3,
        integral_threshold: 5e-6,
        kind: ControllerKind::NlI,
        ..Default::default()
    };
    let v = ExportValues::new(&c, 10.0, 1e-6, 0.039);
    let e = Fixed::new(&v).unwrap_err();
    assert!(
        e.message.contains("integral gain per sample") && e.message.contains("rounds to 0 in Q24"),
        "{e}"
    );
    // the scale the error names works
    let Some(Remedy::DacScaleAtMost {
        v_per_count: safe, ..
    }) = e.remedy
    else {
        panic!("no scale named: {e}")
    };
    let v = ExportValues::new(&c, 10.0, 1e-6, safe * 0.99);
    assert!(Fixed::new(&v).is_ok());
}
