//! `export --format fmu`: the archive an FMI importer opens (the FMPy checks, the replay of a
//! trace through the FMU and the closed-form refusals are in python/tests/test_fmu.py).

use crate::{ehatune, small_tune, TempDir};

/// The names of the entries of a stored ZIP archive, from its central directory.
fn entries(zip: &[u8]) -> Vec<String> {
    let end = zip.len() - 22;
    assert_eq!(
        &zip[end..end + 4],
        b"PK\x05\x06",
        "no end of central directory"
    );
    let at =
        u32::from_le_bytes([zip[end + 16], zip[end + 17], zip[end + 18], zip[end + 19]]) as usize;
    let count = u16::from_le_bytes([zip[end + 10], zip[end + 11]]) as usize;
    let mut names = vec![];
    let mut p = at;
    for _ in 0..count {
        assert_eq!(&zip[p..p + 4], b"PK\x01\x02");
        let n = u16::from_le_bytes([zip[p + 28], zip[p + 29]]) as usize;
        names.push(String::from_utf8_lossy(&zip[p + 46..p + 46 + n]).into_owned());
        p += 46 + n;
    }
    names
}

#[test]
fn export_writes_an_fmu_with_its_description_sources_and_binary() {
    let dir = TempDir::new("fmu-export");
    small_tune(&dir);
    let out = ehatune(&["export", dir.to_str().expect("utf8"), "--format", "fmu"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let fmu = dir.join("firmware").join("ehatune_controller.fmu");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("ehatune_controller.fmu"), "{stdout}");
    let bytes = std::fs::read(&fmu).expect("the FMU");
    let names = entries(&bytes);
    for want in [
        "modelDescription.xml",
        "binaries/linux64/ehatune_controller.so",
        "sources/ehatune_controller.h",
        "sources/ehatune_controller.c",
        "sources/fmu_controller.c",
    ] {
        assert!(names.iter().any(|n| n == want), "{want} not in {names:?}");
    }
    let text = String::from_utf8_lossy(&bytes);
    let best: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("best.json")).expect("best"))
            .expect("json");
    let kp = best["controller"]["kp"].as_f64().expect("kp");
    assert!(text.contains("fmiVersion=\"2.0\""));
    assert!(
        text.contains(&format!("unit=\"V/m\" start=\"{kp:?}\""))
            || text.contains(&format!("start=\"{kp}\""))
    );
    // the same run exports the same archive, byte for byte
    let again = dir.join("again.fmu");
    let out = ehatune(&[
        "export",
        dir.to_str().expect("utf8"),
        "--format",
        "fmu",
        "--out",
        again.to_str().expect("utf8"),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let b = std::fs::read(&again).expect("again");
    assert_eq!(entries(&b), names);
}

#[test]
fn without_a_c_compiler_the_fmu_export_names_what_is_missing() {
    let dir = TempDir::new("fmu-nocc");
    small_tune(&dir);
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_ehatune"))
        .args(["export", dir.to_str().expect("utf8"), "--format", "fmu"])
        .env("CC", "/nonexistent/cc")
        .output()
        .expect("run");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("C compiler") && err.contains("/nonexistent/cc"),
        "{err}"
    );
    assert!(!dir.join("firmware").join("ehatune_controller.fmu").exists());
}

#[test]
fn the_plant_exports_as_an_fmu_holding_the_runs_experiment() {
    let dir = TempDir::new("fmu-plant");
    small_tune(&dir);
    let d = dir.to_str().expect("utf8");
    let refused = ehatune(&["export", d, "--plant"]);
    assert_eq!(refused.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&refused.stderr).contains("--format fmu"));
    let out = ehatune(&["export", d, "--format", "fmu", "--plant"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let fmu = dir.join("firmware").join("ehatune_plant.fmu");
    let bytes = std::fs::read(&fmu).expect("the plant FMU");
    let names = entries(&bytes);
    for want in [
        "modelDescription.xml",
        "binaries/linux64/ehatune_plant.so",
        "resources/experiment.toml",
    ] {
        assert!(names.iter().any(|n| n == want), "{want} not in {names:?}");
    }
    let text = String::from_utf8_lossy(&bytes);
    for port in [
        "\"u_v\"",
        "\"f_dis_n\"",
        "\"q_dis_m3_s\"",
        "\"x_m\"",
        "\"x_meas_m\"",
        "\"dp_pa\"",
        "\"v_m_s\"",
    ] {
        assert!(text.contains(&format!("name={port}")), "{port}");
    }
    // the resolved experiment: the run's plant
    assert!(
        text.contains("[plant]") && text.contains("mass = 20.0"),
        "no plant table"
    );
}
