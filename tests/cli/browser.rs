//! report.html in a real browser: headless Chromium draws every plot (non-blank, coloured data
//! inside each figure) and the page asks for no resource it does not hold.
//!
//! Skipped, with a message, when no Chromium is found (`EHATUNE_CHROMIUM`, or `chromium`,
//! `chromium-browser`, `google-chrome` on PATH), unless `EHATUNE_REQUIRE_BROWSER=1` (set by
//! .ci/run once it has installed Chromium), which makes a missing browser a failure.

use std::path::{Path, PathBuf};
use std::process::Command;

use super::{ehatune, TempDir, SMALL};

fn chromium() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("EHATUNE_CHROMIUM") {
        return Some(PathBuf::from(p));
    }
    let path = std::env::var_os("PATH")?;
    for dir in std::env::split_paths(&path) {
        for name in ["chromium", "chromium-browser", "google-chrome"] {
            let p = dir.join(name);
            if p.is_file() {
                return Some(p);
            }
        }
    }
    None
}

/// Runs headless Chromium on `page` with `extra` arguments; its stdout.
fn run_chromium(exe: &Path, profile: &Path, extra: &[String], page: &Path) -> String {
    let out = Command::new(exe)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--hide-scrollbars",
            "--allow-file-access-from-files",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(extra)
        .arg(format!("file://{}", page.display()))
        .output()
        .expect("chromium runs");
    assert!(out.status.success(), "chromium failed: {out:?}");
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Measures every figure's drawing and records resource errors into `<pre id="probe">`.
const PROBE: &str = r#"<script>
window.__errors = [];
addEventListener('error', e => { const t = e.target; window.__errors.push(t && (t.src || t.href) || String(e.message)); }, true);
addEventListener('load', () => {
  const figs = [...document.querySelectorAll('figure')].map(f => {
    const s = f.querySelector('svg');
    if (!s) return null;
    const r = s.getBoundingClientRect();
    return [r.left + scrollX, r.top + scrollY, r.width, r.height, s.querySelectorAll('path,polyline,line,rect,circle,polygon').length];
  });
  const external = [...document.querySelectorAll('[src],link[href],image[href]')].map(e => e.getAttribute('src') || e.getAttribute('href'));
  const pre = document.createElement('pre');
  pre.id = 'probe';
  pre.textContent = JSON.stringify({ figs, external, errors: window.__errors, height: document.documentElement.scrollHeight });
  document.body.appendChild(pre);
});
</script>"#;

#[test]
fn report_html_draws_every_plot_in_chromium() {
    let Some(exe) = chromium() else {
        if std::env::var_os("EHATUNE_REQUIRE_BROWSER").is_some() {
            panic!("EHATUNE_REQUIRE_BROWSER is set but no Chromium was found");
        }
        eprintln!(
            "skipped: no Chromium to render report.html in (apt-get install chromium, or set EHATUNE_CHROMIUM)"
        );
        return;
    };
    let tmp = TempDir::new("browser");
    let run = tmp.join("run");
    let mut args = vec!["tune", "experiments/default.toml", "--quiet", "--out"];
    args.push(run.to_str().expect("UTF-8"));
    args.extend(SMALL);
    let o = ehatune(&args);
    assert!(o.status.success(), "{o:?}");
    let html = std::fs::read_to_string(run.join("report.html")).expect("report.html");
    let probe_page = run.join("probe.html");
    std::fs::write(
        &probe_page,
        html.replacen("<head>", &format!("<head>{PROBE}"), 1),
    )
    .expect("write probe.html");
    let profile = tmp.join("profile");
    let dom = run_chromium(
        &exe,
        &profile,
        &[
            "--dump-dom".into(),
            "--virtual-time-budget=5000".into(),
            "--window-size=1000,1000".into(),
        ],
        &probe_page,
    );
    let json = dom
        .split("<pre id=\"probe\">")
        .nth(1)
        .and_then(|s| s.split("</pre>").next())
        .unwrap_or_else(|| panic!("the probe did not run:\n{}", &dom[..dom.len().min(2000)]))
        .replace("&quot;", "\"")
        .replace("&amp;", "&");
    let v: serde_json::Value = serde_json::from_str(&json).expect("probe JSON");
    assert_eq!(
        v["external"].as_array().map(Vec::len),
        Some(0),
        "external resources: {v}"
    );
    assert_eq!(
        v["errors"].as_array().map(Vec::len),
        Some(0),
        "load errors: {v}"
    );
    let figs = v["figs"].as_array().expect("figures");
    assert!(figs.len() >= 7, "only {} figures", figs.len());
    let height = v["height"].as_f64().expect("height").ceil() as u32;
    // the whole page in one screenshot, the same width as the probe's layout
    let shot = tmp.join("shot.png");
    run_chromium(
        &exe,
        &profile,
        &[
            format!("--screenshot={}", shot.display()),
            format!("--window-size=1000,{height}"),
        ],
        &run.join("report.html"),
    );
    let decoder = png::Decoder::new(std::fs::File::open(&shot).expect("screenshot"));
    let mut reader = decoder.read_info().expect("PNG");
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).expect("PNG frame");
    let channels = info.color_type.samples();
    let (w, h) = (info.width as usize, info.height as usize);
    for (i, f) in figs.iter().enumerate() {
        let f: Vec<f64> = f
            .as_array()
            .unwrap_or_else(|| panic!("figure {i} has no SVG"))
            .iter()
            .map(|x| x.as_f64().unwrap_or(0.0))
            .collect();
        assert!(
            f[2] > 200.0 && f[3] > 150.0,
            "figure {i} is {}×{} px",
            f[2],
            f[3]
        );
        assert!(f[4] > 20.0, "figure {i} has only {} shapes", f[4]);
        let (x0, y0) = (f[0] as usize, f[1] as usize);
        let (x1, y1) = (
            ((f[0] + f[2]) as usize).min(w),
            ((f[1] + f[3]) as usize).min(h),
        );
        let (mut inked, mut coloured, mut total) = (0usize, 0usize, 0usize);
        for y in y0..y1 {
            for x in x0..x1 {
                let p = &buf[(y * w + x) * channels..][..3];
                let (mx, mn) = (*p.iter().max().unwrap_or(&0), *p.iter().min().unwrap_or(&0));
                total += 1;
                if mn < 200 {
                    inked += 1;
                }
                if mx - mn > 80 {
                    coloured += 1;
                }
            }
        }
        let frac = inked as f64 / total.max(1) as f64;
        assert!(
            frac > 0.01,
            "figure {i} is blank ({:.2} % inked)",
            frac * 100.0
        );
        assert!(
            coloured > 200,
            "figure {i} has no coloured data ({coloured} px)"
        );
    }
}
