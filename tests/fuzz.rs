//! Property tests over the inputs a user hands freshet: mutated scenes and mutated DEMs of all
//! four formats must give a scene or a clear error, never a panic (proptest; a panic fails the
//! case, and proptest shrinks it to a small reproducer). Each test prints how many cases ran.

mod common;
use freshet::scene::dem::{read_dem, DemOptions};
use freshet::scene::Scene;
use proptest::prelude::*;
use proptest::test_runner::{Config, TestRng, TestRunner};
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Tokens that matter to TOML and to the scene's checks.
const TOKENS: &[&str] = &[
    "",
    "0",
    "-1",
    "1e308",
    "-1e308",
    "nan",
    "inf",
    "\"",
    "[",
    "]",
    "{",
    "}",
    "=",
    ",",
    "\n",
    "[[water]]\n",
    "[[inflow]]\n",
    "ü",
    "99999999999",
    "0.0",
    "x",
    "#",
    "'",
    "true",
    "1e-300",
    "rect = [0.0, 0.0, 1e9, 1e9]",
    "level = 1e9",
    "polygon = [[0,0]]",
];

/// A text edit: at a position, delete some characters and insert a token.
fn edits() -> impl Strategy<Value = Vec<(prop::sample::Index, usize, usize)>> {
    prop::collection::vec(
        (any::<prop::sample::Index>(), 0usize..12, 0..TOKENS.len()),
        1..6,
    )
}

fn apply(text: &str, edits: &[(prop::sample::Index, usize, usize)]) -> String {
    let mut chars: Vec<char> = text.chars().collect();
    for (at, del, tok) in edits {
        let i = at.index(chars.len() + 1);
        let end = (i + del).min(chars.len());
        chars.splice(i..end, TOKENS[*tok].chars());
    }
    chars.into_iter().collect()
}

/// A runner for `cases` cases (times `FRESHET_FUZZ_SCALE`, default 5, for a longer hunt),
/// from a fixed seed, so CI runs the same cases every time. At scale 1 the scene hunt missed a
/// panic (a 1e20 m spacing asking for 1e20 bed-smoothing weights) that scale 20 found.
fn runner(cases: u32) -> TestRunner {
    let scale: u32 = std::env::var("FRESHET_FUZZ_SCALE")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(5);
    let config = Config {
        cases: cases * scale,
        failure_persistence: None,
        ..Config::default()
    };
    let rng = TestRng::deterministic_rng(config.rng_algorithm);
    TestRunner::new_with_rng(config, rng)
}

#[test]
fn mutated_scenes_never_panic() {
    let dir = common::scenes_dir();
    let texts: Vec<(String, String)> = common::shipped_scene_files()
        .into_iter()
        .filter(|f| f != "merewether.toml")
        .map(|f| {
            let t = std::fs::read_to_string(dir.join(&f)).unwrap();
            (f, t)
        })
        .collect();
    count_refusals(
        "mutated scenes",
        1500,
        &(0..texts.len(), edits()),
        |(k, e)| {
            let (name, text) = &texts[k];
            Scene::from_text(&apply(text, &e), name, "fuzz", &dir, &[]).is_err()
        },
    );
}

/// Runs `cases` inputs from `strategy` through `refused` (true: a clear error), failing on a
/// panic, and prints how many ran and how many were refused.
fn count_refusals<S: Strategy>(
    what: &str,
    cases: u32,
    strategy: &S,
    refused: impl Fn(S::Value) -> bool,
) {
    let ran = AtomicUsize::new(0);
    let errors = AtomicUsize::new(0);
    runner(cases)
        .run(strategy, |v| {
            ran.fetch_add(1, Ordering::Relaxed);
            if refused(v) {
                errors.fetch_add(1, Ordering::Relaxed);
            }
            Ok(())
        })
        .unwrap();
    eprintln!(
        "{what}: {} cases, {} refused with an error, 0 panics",
        ran.into_inner(),
        errors.into_inner()
    );
}

/// Byte edits on a binary or text file: flips, runs of 0x00/0xFF, truncation.
fn byte_edits() -> impl Strategy<
    Value = (
        Vec<(prop::sample::Index, u8, usize)>,
        Option<prop::sample::Index>,
    ),
> {
    (
        prop::collection::vec((any::<prop::sample::Index>(), any::<u8>(), 1usize..9), 1..8),
        prop::option::of(any::<prop::sample::Index>()),
    )
}

fn mutate_bytes(
    seed: &[u8],
    (edits, cut): &(
        Vec<(prop::sample::Index, u8, usize)>,
        Option<prop::sample::Index>,
    ),
) -> Vec<u8> {
    let mut b = seed.to_vec();
    for (at, v, n) in edits {
        let i = at.index(b.len());
        let fill = match v % 3 {
            0 => 0x00,
            1 => 0xFF,
            _ => *v,
        };
        for x in b.iter_mut().skip(i).take(*n) {
            *x = fill;
        }
    }
    if let Some(c) = cut {
        b.truncate(c.index(b.len() + 1));
    }
    b
}

/// What a PNG heightmap needs (the other formats ignore these).
fn dem_options() -> DemOptions {
    DemOptions {
        height_scale: Some(0.01),
        cell: Some(2.0),
        ..Default::default()
    }
}

/// Runs `cases` mutations of `seed` through `read_dem` as a file with extension `ext`.
fn fuzz_dem(ext: &str, seed: &[u8], cases: u32) {
    let seed_read = read_dem(&write_temp(ext, seed).1, &dem_options());
    assert!(
        seed_read.is_ok(),
        "the {ext} seed itself reads: {seed_read:?}"
    );
    let what = format!("mutated .{ext} DEMs");
    count_refusals(&what, cases, &byte_edits(), |e| {
        let (_dir, path) = write_temp(ext, &mutate_bytes(seed, &e));
        read_dem(&path, &dem_options()).is_err()
    });
}

fn write_temp(ext: &str, bytes: &[u8]) -> (tempfile::TempDir, std::path::PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(format!("dem.{ext}"));
    std::fs::write(&path, bytes).unwrap();
    (dir, path)
}

#[test]
fn mutated_asc_dems_never_panic() {
    let mut text = String::from(
        "ncols 6\nnrows 4\nxllcorner 100\nyllcorner 200\ncellsize 2\nNODATA_value -9999\n",
    );
    for r in 0..4 {
        let row: Vec<String> = (0..6).map(|i| format!("{}.5", r * 6 + i)).collect();
        text.push_str(&row.join(" "));
        text.push('\n');
    }
    fuzz_dem("asc", text.as_bytes(), 300);
    // And edits of the text itself (numbers, tokens, lines), which reach past the first parse.
    count_refusals("text-edited .asc DEMs", 600, &edits(), |e| {
        let (_dir, path) = write_temp("asc", apply(&text, &e).as_bytes());
        read_dem(&path, &dem_options()).is_err()
    });
}

#[test]
fn mutated_geotiffs_never_panic() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let seed = std::fs::read(data.join("terrain/zh_dem_25.tif")).unwrap();
    fuzz_dem("tif", &seed, 150);
}

#[test]
fn mutated_pngs_never_panic() {
    let mut seed = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut seed, 8, 5);
        enc.set_color(png::ColorType::Grayscale);
        enc.set_depth(png::BitDepth::Sixteen);
        let mut w = enc.write_header().unwrap();
        let px: Vec<u8> = (0..40u16).flat_map(|v| (v * 1000).to_be_bytes()).collect();
        w.write_image_data(&px).unwrap();
    }
    fuzz_dem("png", &seed, 400);
}

#[test]
fn mutated_npz_dems_never_panic() {
    let elev: Vec<u8> = (0..12)
        .flat_map(|v| (v as f64 * 3.0).to_le_bytes())
        .collect();
    use common::{npy, npz};
    let scalar = |v: f64| npy("<f8", "()", &v.to_le_bytes());
    let seed = npz(&[
        ("elevation", npy("<f8", "(3, 4)", &elev)),
        ("dx", scalar(10.0)),
        ("dy", scalar(10.0)),
        ("xmin", scalar(500.0)),
        ("ymin", scalar(900.0)),
    ]);
    fuzz_dem("npz", &seed, 600);
}

/// The seeds are read as they should be (so the mutations start from valid files).
#[test]
fn fuzz_seeds_are_valid() {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/default.toml");
    assert!(Scene::load(&p, &[]).is_ok());
}
