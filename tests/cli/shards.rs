//! Sharded sweeps: `sweep --shard K/N` in separate processes, `merge`, and the cluster job
//! files of experiments/cluster run with stub schedulers.

use std::path::{Path, PathBuf};
use std::process::Command;

use super::{ehatune, ok, root, TempDir};

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_ehatune")
}

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// The files of a run folder that must be byte-identical between a merged run and the
/// same sweep run whole; the firmware names its run folder, so that name is replaced.
fn assert_same_run(whole: &Path, merged: &Path) {
    for f in ["evaluations.csv", "history.csv", "best.json"] {
        assert!(
            read(&whole.join(f)) == read(&merged.join(f)),
            "{f} differs between {} and {}",
            whole.display(),
            merged.display()
        );
    }
    // the firmware names its run folder (and checksums that name): the rest is the same
    let json = |d: &Path| -> serde_json::Value {
        serde_json::from_slice(&read(&d.join("firmware/controller.json"))).expect("json")
    };
    let (x, y) = (json(whole), json(merged));
    for k in [
        "experiment_sha256",
        "candidate",
        "si",
        "firmware",
        "margins",
    ] {
        assert_eq!(x[k], y[k], "firmware/controller.json `{k}` differs");
    }
    let code = |d: &Path| -> Vec<String> {
        String::from_utf8_lossy(&read(&d.join("firmware/ehatune_controller.h")))
            .lines()
            .filter(|l| !l.contains("run \"") && !l.to_lowercase().contains("checksum"))
            .map(String::from)
            .collect()
    };
    assert_eq!(
        code(whole),
        code(merged),
        "firmware/ehatune_controller.h differs"
    );
}

/// A sweep of experiments/sweep.toml shrunk to `candidates` points on 4 scenarios, as a file
/// in `dir` (for the job files, which take an experiment path only).
fn small_sweep_file(dir: &Path, candidates: usize) -> PathBuf {
    let text = std::fs::read_to_string(root().join("experiments/sweep.toml")).expect("sweep.toml");
    let text = text
        .replace("candidates = 4096", &format!("candidates = {candidates}"))
        .replace("count = 16", "count = 4");
    assert!(text.contains(&format!("candidates = {candidates}")));
    std::fs::create_dir_all(dir).expect("mkdir");
    let p = dir.join("small-sweep.toml");
    std::fs::write(&p, text).expect("write");
    p
}

/// The 40-point small sweep file in `dir` and its whole run (`dir`/whole).
fn whole_small_sweep(dir: &Path) -> (PathBuf, PathBuf) {
    let exp = small_sweep_file(dir, 40);
    let whole = dir.join("whole");
    let (e, w) = (exp.to_str().expect("utf8"), whole.to_str().expect("utf8"));
    ok(&ehatune(&["sweep", e, "--quiet", "--out", w]), "whole");
    (exp, whole)
}

#[test]
fn three_shards_in_separate_processes_merge_byte_identical_to_the_whole_sweep() {
    let t = TempDir::new("shards-three");
    let whole = t.join("whole");
    let w = whole.to_str().expect("utf8");
    ok(
        &ehatune(&["sweep", "experiments/sweep.toml", "--quiet", "--out", w]),
        "whole sweep",
    );
    // the local script: three background processes, then the merge
    let out = Command::new("bash")
        .arg("experiments/cluster/local-shards.sh")
        .args(["experiments/sweep.toml", "3"])
        .arg(t.join("sharded"))
        .env("EHATUNE", bin())
        .current_dir(root())
        .output()
        .expect("bash runs");
    ok(&out, "local-shards.sh");
    let merged = t.join("sharded/run");
    assert_same_run(&whole, &merged);
    // each shard's manifest names its part
    let m: serde_json::Value =
        serde_json::from_slice(&read(&t.join("sharded/shards/shard-1/manifest.json")))
            .expect("json");
    assert_eq!(m["shard"]["index"], 1);
    assert_eq!(m["shard"]["count"], 3);
    assert_eq!(m["shard"]["first"], 1365);
    assert_eq!(m["shard"]["end"], 2730);
    assert_eq!(m["status"], "complete");
    let m: serde_json::Value =
        serde_json::from_slice(&read(&merged.join("manifest.json"))).expect("json");
    assert_eq!(m["merged_shards"], 3);
    assert_eq!(m["evaluations"], 4096);
    let report = String::from_utf8_lossy(&read(&merged.join("report.md"))).into_owned();
    assert!(
        report.contains("in 3 shards run apart and merged"),
        "{report}"
    );
}

/// Copies folder `a` to `b` (files only, one level of subfolders).
fn copy_dir(a: &Path, b: &Path) {
    std::fs::create_dir_all(b).expect("mkdir");
    for e in std::fs::read_dir(a).expect("read_dir").flatten() {
        let p = e.path();
        if p.is_file() {
            std::fs::copy(&p, b.join(e.file_name())).expect("copy");
        }
    }
}

#[test]
fn merge_refuses_a_missing_a_duplicate_a_foreign_and_an_unfinished_shard() {
    let t = TempDir::new("shards-refuse");
    let dir = |n: &str| t.join(n).to_str().expect("utf8").to_owned();
    let shard = |k: usize, name: &str, sets: &[&str]| {
        let mut args = vec!["sweep", "experiments/sweep.toml", "--quiet"];
        args.extend([
            "--set",
            "search.candidates=48",
            "--set",
            "scenarios.count=2",
        ]);
        args.extend(sets);
        let s = format!("{k}/3");
        let d = dir(name);
        args.extend(["--shard", &s, "--out", &d]);
        ok(&ehatune(&args), name);
    };
    for k in 0..3 {
        shard(k, &format!("s{k}"), &[]);
    }
    shard(1, "other", &["--set", "seed=8"]);
    let merge = |shards: &[&str], out: &str| {
        let mut args = vec!["merge".to_owned()];
        args.extend(shards.iter().map(|s| dir(s)));
        args.extend(["--out".to_owned(), dir(out), "--quiet".to_owned()]);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        ehatune(&args)
    };
    let refused = |shards: &[&str], needles: &[&str]| {
        let out = merge(shards, "never");
        let err = String::from_utf8_lossy(&out.stderr).into_owned();
        assert_eq!(out.status.code(), Some(2), "{shards:?}: {err}");
        for n in needles {
            assert!(err.contains(n), "{shards:?}: `{n}` not in: {err}");
        }
        assert!(
            !t.join("never").exists(),
            "a refused merge wrote its folder"
        );
    };
    refused(
        &["s0", "s2"],
        &["missing shard 1/3 (rows 16..32)", "--shard K/3"],
    );
    copy_dir(&t.join("s1"), &t.join("s1-copy"));
    refused(
        &["s0", "s1", "s1-copy", "s2"],
        &["shard 1/3 is given twice", "s1-copy"],
    );
    refused(&["s0", "s1", "s1", "s2"], &["s1 is given twice"]);
    refused(&["s0", "other", "s2"], &["another experiment", "other"]);
    copy_dir(&t.join("s2"), &t.join("s2-killed"));
    let m = t.join("s2-killed/manifest.json");
    let text = String::from_utf8_lossy(&read(&m)).replace("\"complete\"", "\"running\"");
    std::fs::write(&m, text).expect("write");
    refused(
        &["s0", "s1", "s2-killed"],
        &["shard 2/3", "s2-killed", "unfinished", "sweep --resume"],
    );
    // a folder of a whole run is not a shard
    refused(&["s0", "s1", "s2", "."], &["is not a run folder"]);
    // and the complete set merges
    let out = merge(&["s2", "s0", "s1"], "merged");
    ok(&out, "merge");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("merged 3 shards"), "{stdout}");
    assert!(t.join("merged/report.md").is_file());
}

/// A stub `sbatch` that runs the script at once: each task of `--array=A-B` in turn with
/// the SLURM_ARRAY_* variables set; prints a job id like `sbatch --parsable`. A stub `srun`
/// runs its command.
const SBATCH: &str = r#"#!/usr/bin/env bash
set -euo pipefail
array="" script=""
for a in "$@"; do
  case $a in
    --array=*) array=${a#--array=} ;;
    --parsable|--export=*|--dependency=*) ;;
    -*) echo "stub sbatch: unexpected option $a" >&2; exit 2 ;;
    *) script=$a ;;
  esac
done
[ -f "$script" ] || { echo "stub sbatch: no script $script" >&2; exit 2; }
# the script's own #SBATCH lines must be options sbatch takes
grep '^#SBATCH' "$script" | while read -r _ opt; do
  case $opt in --job-name=*|--array=*|--cpus-per-task=*|--mem-per-cpu=*|--mem=*|--time=*|--output=*|--requeue) ;;
    *) echo "stub sbatch: unknown #SBATCH $opt" >&2; exit 2 ;; esac
done
export SLURM_CPUS_PER_TASK=1
if [ -n "$array" ]; then
  lo=${array%-*} hi=${array#*-}
  for ((i = lo; i <= hi; i++)); do
    SLURM_ARRAY_TASK_ID=$i SLURM_ARRAY_TASK_MIN=$lo SLURM_ARRAY_TASK_COUNT=$((hi - lo + 1)) bash "$script" >&2
  done
else
  bash "$script" >&2
fi
echo $RANDOM
"#;

fn stub_bin(dir: &Path) -> String {
    use std::os::unix::fs::PermissionsExt;
    std::fs::create_dir_all(dir).expect("mkdir");
    for (name, text) in [
        ("sbatch", SBATCH),
        ("srun", "#!/usr/bin/env bash\nexec \"$@\"\n"),
    ] {
        let p = dir.join(name);
        std::fs::write(&p, text).expect("write stub");
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o755)).expect("chmod");
    }
    let bin_dir = Path::new(bin()).parent().expect("bin dir").to_owned();
    format!(
        "{}:{}:{}",
        dir.display(),
        bin_dir.display(),
        std::env::var("PATH").unwrap_or_default()
    )
}

#[test]
fn the_slurm_scripts_run_their_shards_and_merge_with_stub_schedulers() {
    let t = TempDir::new("shards-slurm");
    let (exp, whole) = whole_small_sweep(&t);
    let path = stub_bin(&t.join("stubs"));
    let results = t.join("slurm");
    let out = Command::new("bash")
        .arg("experiments/cluster/slurm-submit.sh")
        .arg(&exp)
        .arg("3")
        .arg(&results)
        .env("PATH", path)
        .env_remove("EHATUNE")
        .current_dir(root())
        .output()
        .expect("bash");
    ok(&out, "slurm-submit.sh");
    assert!(String::from_utf8_lossy(&out.stdout).contains("merge job"));
    assert_same_run(&whole, &results.join("run"));
    // the array in the script's header is what its comment says
    let sweep = std::fs::read_to_string(root().join("experiments/cluster/slurm-sweep.sbatch"))
        .expect("read");
    assert!(sweep.contains("#SBATCH --array=0-63"));
}

/// The `command:` of the container in a Job manifest: the `sh -c` string, unescaped.
fn container_command(yaml: &str) -> String {
    let line = yaml
        .lines()
        .find(|l| {
            l.trim_start()
                .starts_with("command: [\"/bin/sh\", \"-c\", ")
        })
        .expect("a /bin/sh -c command");
    let start = line.find("\"-c\", \"").expect("-c") + 7;
    let body = &line[start..line.rfind("\"]").expect("end")];
    body.replace("\\\"", "\"")
}

/// The value of env var `name` in a manifest.
fn env_value(yaml: &str, name: &str) -> String {
    let mut lines = yaml.lines();
    while let Some(l) = lines.next() {
        if l.trim() == format!("- name: {name}") {
            let v = lines.next().expect("value line").trim();
            return v
                .trim_start_matches("value:")
                .trim()
                .trim_matches('"')
                .to_owned();
        }
    }
    panic!("no env {name}")
}

#[test]
fn the_kubernetes_indexed_job_runs_its_shards_and_merge() {
    let t = TempDir::new("shards-k8s");
    let (exp, whole) = whole_small_sweep(&t);
    let read_yaml = |f: &str| {
        std::fs::read_to_string(root().join("experiments/cluster").join(f)).expect("yaml")
    };
    let (job, merge) = (read_yaml("k8s-sweep.yaml"), read_yaml("k8s-merge.yaml"));
    assert!(job.contains("completionMode: Indexed"));
    let completions: String = job
        .lines()
        .find_map(|l| {
            l.trim()
                .strip_prefix("completions:")
                .map(|v| v.trim().to_owned())
        })
        .expect("completions");
    assert_eq!(
        completions,
        env_value(&job, "SHARDS"),
        "completions and SHARDS differ"
    );
    assert_eq!(env_value(&job, "RESULTS"), env_value(&merge, "RESULTS"));
    // run each index's command as its pod would, with 3 shards and local paths
    let path = stub_bin(&t.join("stubs"));
    let results = t.join("k8s");
    let run = |cmd: &str, index: Option<usize>| {
        let mut c = Command::new("/bin/sh");
        c.args(["-c", cmd])
            .env("PATH", &path)
            .env("EXPERIMENT", &exp)
            .env("RESULTS", &results)
            .env("SHARDS", "3")
            .current_dir(root());
        if let Some(k) = index {
            c.env("JOB_COMPLETION_INDEX", k.to_string());
        }
        let out = c.output().expect("sh");
        ok(&out, cmd);
    };
    let shard_cmd = container_command(&job);
    for k in [2, 0, 1] {
        run(&shard_cmd, Some(k));
    }
    run(&container_command(&merge), None);
    assert_same_run(&whole, &results.join("run"));
}

#[test]
fn simulate_and_verify_shards_merge_into_what_the_whole_commands_write() {
    let t = TempDir::new("shards-episodes");
    let s = |p: &Path| p.to_str().expect("utf8").to_owned();
    // simulate --scenarios 40 as 3 shards against --json and --per-scenario
    let whole_json = ehatune(&[
        "simulate",
        "experiments/default.toml",
        "--scenarios",
        "40",
        "--json",
    ]);
    ok(&whole_json, "simulate --json");
    let per = t.join("per-scenario.csv");
    ok(
        &ehatune(&[
            "simulate",
            "experiments/default.toml",
            "--scenarios",
            "40",
            "--per-scenario",
            &s(&per),
        ]),
        "simulate --per-scenario",
    );
    let mut dirs = vec![];
    for k in [1, 0, 2] {
        let d = t.join(format!("sim-{k}"));
        let shard = format!("{k}/3");
        ok(
            &ehatune(&[
                "simulate",
                "experiments/default.toml",
                "--scenarios",
                "40",
                "--shard",
                &shard,
                "--out",
                &s(&d),
            ]),
            "simulate shard",
        );
        dirs.push(s(&d));
    }
    let merged = t.join("sim-merged");
    let mut args = vec!["merge"];
    args.extend(dirs.iter().map(String::as_str));
    let m = s(&merged);
    args.extend(["--out", &m]);
    ok(&ehatune(&args), "merge simulate");
    assert!(
        read(&merged.join("scenarios.json")) == whole_json.stdout,
        "scenarios.json differs from --json"
    );
    assert!(
        read(&merged.join("per-scenario.csv")) == read(&per),
        "per-scenario.csv differs"
    );
    // a simulate shard and a sweep shard do not merge
    let sweep_shard = t.join("sweep-0");
    ok(
        &ehatune(&[
            "sweep",
            "experiments/sweep.toml",
            "--quiet",
            "--set",
            "search.candidates=8",
            "--set",
            "scenarios.count=2",
            "--shard",
            "0/3",
            "--out",
            &s(&sweep_shard),
        ]),
        "sweep shard",
    );
    let out = ehatune(&[
        "merge",
        &dirs[1],
        &s(&sweep_shard),
        "--out",
        &s(&t.join("never")),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("is a shard of `sweep`, the first one given of `simulate`"),
        "{err}"
    );

    // verify's Monte Carlo as 2 shards against the whole verify
    let run = t.join("run");
    super::small_tune(&run);
    let whole = t.join("verify-whole");
    let v = ehatune(&[
        "verify",
        &s(&run),
        "--scenarios",
        "64",
        "--quiet",
        "--out",
        &s(&whole),
    ]);
    let code = v.status.code();
    assert!(
        matches!(code, Some(0 | 1)),
        "{}",
        String::from_utf8_lossy(&v.stderr)
    );
    let mut vdirs = vec![];
    for k in 0..2 {
        let d = t.join(format!("verify-{k}"));
        let shard = format!("{k}/2");
        ok(
            &ehatune(&[
                "verify",
                &s(&run),
                "--scenarios",
                "64",
                "--shard",
                &shard,
                "--out",
                &s(&d),
            ]),
            "verify shard",
        );
        vdirs.push(s(&d));
    }
    let vm = t.join("verify-merged");
    let out = ehatune(&["merge", &vdirs[0], &vdirs[1], "--out", &s(&vm), "--quiet"]);
    assert_eq!(
        out.status.code(),
        code,
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for f in [
        "verify.json",
        "per-scenario.csv",
        "worst-objective.csv",
        "worst.svg",
    ] {
        assert!(
            read(&whole.join(f)) == read(&vm.join(f)),
            "{f} differs between the whole and the merged verify"
        );
    }
}

/// A shard whose best row was edited and its checksum chain re-made (with the library's
/// own writer, as someone who read the format would) passes every check of the chain; the
/// merge scores that row again and refuses, leaving no half-made folder.
#[test]
fn merge_refuses_a_shard_whose_row_was_edited_and_re_chained() {
    use ehatune_tuner::runfolder::evaluations::EvaluationsWriter;
    let t = TempDir::new("shards-rechained");
    let dir = |n: &str| t.join(n).to_str().expect("utf8").to_owned();
    for k in 0..2 {
        let (s, d) = (format!("{k}/2"), dir(&format!("s{k}")));
        let args = [
            "sweep",
            "experiments/sweep.toml",
            "--quiet",
            "--set",
            "search.candidates=16",
            "--set",
            "scenarios.count=2",
            "--shard",
            &s,
            "--out",
            &d,
        ];
        ok(&ehatune(&args), &d);
    }
    let path = t.join("s0/evaluations.csv");
    let text = String::from_utf8_lossy(&read(&path)).into_owned();
    let manifest: serde_json::Value =
        serde_json::from_slice(&read(&t.join("s0/manifest.json"))).expect("manifest");
    let sha = manifest["experiment_sha256"].as_str().expect("sha");
    let mut lines = text.lines();
    let head = lines.next().expect("header");
    let cols: Vec<&str> = head.split(',').collect();
    let at = cols
        .iter()
        .position(|c| *c == "objective")
        .expect("objective");
    let mut w = EvaluationsWriter::create(&path, head, sha).expect("writer");
    for (i, line) in lines.enumerate() {
        // every field but the checksum, row 3's objective lowered to 0.001
        let mut f: Vec<String> = line.split(',').map(String::from).collect();
        f.pop();
        if i == 3 {
            f[at] = "0.001".into();
        }
        w.write_text(&f.join(",")).expect("row");
    }
    w.flush().expect("flush");
    let out = ehatune(&[
        "merge",
        &dir("s0"),
        &dir("s1"),
        "--out",
        &dir("merged"),
        "--quiet",
    ]);
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("row 3 of evaluations.csv holds objective 0.001") && err.contains("edited"),
        "{err}"
    );
    assert!(
        !t.join("merged").exists(),
        "a refused merge left its folder"
    );
}

/// A merge holds one shard's lock at a time: 80 shards merge under a limit of 48 open files.
#[test]
fn many_shards_merge_under_a_small_open_file_limit() {
    let t = TempDir::new("shards-many");
    let exp = small_sweep_file(&t, 80);
    let e = exp.to_str().expect("utf8");
    let mut dirs = vec![];
    for k in 0..80 {
        let (s, d) = (format!("{k}/80"), t.join(format!("s{k}")));
        let d = d.to_str().expect("utf8").to_owned();
        ok(
            &ehatune(&["sweep", e, "--quiet", "--shard", &s, "--out", &d]),
            &d,
        );
        dirs.push(d);
    }
    let merged = t.join("merged");
    let script = format!(
        "ulimit -n 48 && exec {} merge {} --out {} --quiet",
        bin(),
        dirs.join(" "),
        merged.display()
    );
    let out = Command::new("bash")
        .arg("-c")
        .arg(&script)
        .current_dir(root())
        .output()
        .expect("bash runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(merged.join("best.json").is_file());
}
