//! `freshet stress` (issue 8 §2): each case is judged on each backend, the reports are written,
//! and a failing case makes the command fail.

mod common;

use std::path::Path;
use std::process::Command;

fn stress(case: &str, out: &Path) -> std::process::Output {
    let backends = if common::backends().len() > 1 {
        "cpu,gpu"
    } else {
        "cpu"
    };
    Command::new(env!("CARGO_BIN_EXE_freshet"))
        .args(["stress", "--case", case, "--backend", backends, "--out"])
        .arg(out)
        .output()
        .unwrap()
}

#[test]
fn passing_cases_exit_0_and_write_both_reports() {
    let Some(_) = common::data_dir() else { return };
    let dir = tempfile::tempdir().unwrap();
    // The stiff gas law: refused up front with a fixed dt, sub-stepped without NaN when asked.
    let o = stress("stiff_gas", dir.path());
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(text.contains("breaks the CFL bound"), "{text}");
    let csv = std::fs::read_to_string(dir.path().join("stress.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    assert_eq!(rows.len(), 2 * common::backends().len(), "{csv}");
    assert!(
        rows.iter().all(|r| r.split(',').nth(2) == Some("true")),
        "{csv}"
    );
    let md = std::fs::read_to_string(dir.path().join("stress.md")).unwrap();
    assert!(md.contains("| stiff_gas_substepped | cpu | yes |"), "{md}");
}

#[test]
fn a_failing_case_fails_the_command_and_says_why() {
    let Some(_) = common::data_dir() else { return };
    let dir = tempfile::tempdir().unwrap();
    // 100 m of water beside 1 cm: the bore sweeps the light particles ahead faster than the
    // physical bound (measured 129 m/s on the CPU against 62.6; issue 8, not solved).
    let o = stress("deep_beside_shallow", dir.path());
    assert_eq!(o.status.code(), Some(1));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("deep_beside_shallow") && text.contains("> bound"),
        "{text}"
    );
    let md = std::fs::read_to_string(dir.path().join("stress.md")).unwrap();
    assert!(
        md.contains("| deep_beside_shallow | cpu | **no** |"),
        "{md}"
    );
}

/// The cases that pass today keep passing on every backend (a regression guard; the failing
/// ones, deep_beside_shallow and jet_into_wall, are issue 8's open work, and the pit takes two
/// minutes, so `freshet stress` itself is not in CI). lake_merewether passes since the balanced
/// bed's wall term (docs/architecture.md §4.5).
#[test]
fn the_cases_that_pass_keep_passing() {
    let Some(_) = common::data_dir() else { return };
    for case in [
        "lake_zurich",
        "lake_jacksboro",
        "lake_merewether",
        "thin_film",
        "corners",
        "dam_break_zurich",
        "waterfall",
        "beyond_gpu_limit",
        "nodata_release",
    ] {
        let dir = tempfile::tempdir().unwrap();
        let o = stress(case, dir.path());
        assert!(
            o.status.success(),
            "{case}: {}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
    }
}
