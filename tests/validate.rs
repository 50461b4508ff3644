//! `freshet validate` as a report (issue 11): the quick sweep writes report.md, results.csv,
//! validate.json and readable plots, one row per run and look; a model made wrong on purpose
//! fails its limits with exit 1 and says so in the report; bad requests exit 2 and write nothing.

mod common;
use std::path::Path;
use std::process::{Command, Output};

fn validate(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_freshet"))
        .arg("validate")
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap()
}

/// The quick sweep of Ritter alone on the CPU into `v/`.
fn quick_ritter(dir: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "--quick",
        "--case",
        "ritter",
        "--backend",
        "cpu",
        "--out",
        "v",
    ];
    args.extend(extra);
    validate(dir, &args)
}

/// A copy of the shipped scenes in a temporary directory, `edit` applied to one of them.
fn scenes_with(file: &str, edit: impl Fn(String) -> String) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let scenes = dir.path().join("scenes");
    std::fs::create_dir(&scenes).unwrap();
    for f in std::fs::read_dir(common::scenes_dir()).unwrap().flatten() {
        if f.path().is_file() {
            std::fs::copy(f.path(), scenes.join(f.file_name())).unwrap();
        }
    }
    let text = std::fs::read_to_string(scenes.join(file)).unwrap();
    std::fs::write(scenes.join(file), edit(text)).unwrap();
    dir
}

fn csv_rows(path: &Path) -> Vec<std::collections::HashMap<String, String>> {
    let mut r = csv::Reader::from_path(path).unwrap();
    let head = r.headers().unwrap().clone();
    r.records()
        .map(|rec| {
            let rec = rec.unwrap();
            head.iter()
                .zip(rec.iter())
                .map(|(h, v)| (h.to_string(), v.to_string()))
                .collect()
        })
        .collect()
}

#[test]
fn quick_sweep_writes_the_report_tables_and_plots() {
    let dir = scenes_with("ritter.toml", |t| t);
    let o = quick_ritter(dir.path(), &[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "{err}");
    let v = dir.path().join("v");
    // Twice and once the spacing with freshet's defaults, the paper's set at the scene's own.
    let rows = csv_rows(&v.join("results.csv"));
    assert_eq!(rows.len(), 3, "{rows:?}");
    let spacing =
        |r: &std::collections::HashMap<String, String>| r["spacing"].parse::<f64>().unwrap();
    let freshet: Vec<_> = rows.iter().filter(|r| r["model"] == "freshet").collect();
    assert_eq!(freshet.len(), 2);
    assert_eq!(spacing(freshet[0]), 2.0 * spacing(freshet[1]));
    for r in &freshet {
        assert_eq!(r["pass"], "true", "{r:?}");
        let l1: f64 = r["l1"].parse().unwrap();
        assert!(l1 > 1e-4 && l1 <= 0.03, "ritter L1 {l1}");
        assert!(r["wall_s"].parse::<f64>().unwrap() > 0.0);
        assert!(r["steps"].parse::<u64>().unwrap() > 0);
        assert!(r["front_error_m"].parse::<f64>().unwrap() < 0.5);
        assert!(r["volume_vs_exact"].parse::<f64>().unwrap().abs() < 1e-3);
    }
    let paper = rows.iter().find(|r| r["model"] == "paper").unwrap();
    assert_eq!(paper["pass"], "", "the paper's set is reported, not held");
    let report = std::fs::read_to_string(v.join("report.md")).unwrap();
    for want in [
        "**PASS**",
        "## 1. freshet's defaults against the paper's parameters",
        "## 2. Error against run time",
        "## 3. Observed convergence order",
        "error_vs_walltime.png",
        "profiles.png",
    ] {
        assert!(report.contains(want), "report.md lacks {want}:\n{report}");
    }
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(v.join("validate.json")).unwrap()).unwrap();
    assert_eq!(json["runs"].as_array().unwrap().len(), 3);
    let conv = json["convergence"].as_array().unwrap();
    let ours = conv.iter().find(|c| c["model"] == "freshet").unwrap();
    assert_eq!(ours["orders"].as_array().unwrap().len(), 1);
    for stem in ["error_vs_walltime", "profiles"] {
        let png = std::fs::read(v.join(format!("{stem}.png"))).unwrap();
        let decoder = png::Decoder::new(std::io::Cursor::new(png));
        let info = decoder.read_info().unwrap().info().clone();
        assert!(info.width >= 640 && info.height >= 420, "{stem}.png");
        let svg = std::fs::read_to_string(v.join(format!("{stem}.svg"))).unwrap();
        let label = if stem == "profiles" {
            "depth (m)"
        } else {
            "relative L1"
        };
        assert!(svg.starts_with("<svg") && svg.contains(label), "{stem}.svg");
    }
    // No temporary file is left behind.
    for f in std::fs::read_dir(&v).unwrap().flatten() {
        assert!(!f.file_name().to_string_lossy().starts_with('.'), "{f:?}");
    }
}

/// Manning friction in a dam break whose exact solution is frictionless: the front lags, the
/// limit fails, the command exits 1, and the report says which row failed.
#[test]
fn a_model_made_wrong_fails_its_limits() {
    let dir = scenes_with("ritter.toml", |t| {
        format!("{t}\n[friction]\nmanning = 0.05\n")
    });
    let o = quick_ritter(dir.path(), &["--model", "freshet"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("validation checks failed"), "{err}");
    let report = std::fs::read_to_string(dir.path().join("v/report.md")).unwrap();
    assert!(report.contains("**FAIL**"), "{report}");
    let rows = csv_rows(&dir.path().join("v/results.csv"));
    let own = rows.iter().find(|r| r["factor"] == "1.0").unwrap();
    assert_eq!(own["pass"], "false", "{own:?}");
    assert!(own["l1"].parse::<f64>().unwrap() > 0.03);
}

#[test]
fn bad_requests_exit_2_and_write_nothing() {
    let dir = scenes_with("ritter.toml", |t| t);
    for (args, said) in [
        (
            vec!["--case", "nope"],
            "--case nope: no such validation case",
        ),
        (vec!["--scenes", "elsewhere"], "ritter.toml"),
    ] {
        let mut a = args.clone();
        a.extend(["--out", "v", "--backend", "cpu"]);
        let o = validate(dir.path(), &a);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(said), "{args:?}: {err}");
        assert!(!dir.path().join("v").exists(), "{args:?} wrote v/");
    }
}
