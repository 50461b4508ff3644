//! DEM readers on the real data (FRESHET_DATA) and on generated files.

mod common;
use freshet::scene::dem::{read_dem, DemOptions};
use glam::DVec2;

#[test]
fn merewether_esri_ascii() {
    let Some(d) = common::data_dir() else { return };
    let hf = read_dem(
        &d.join("merewether/topography1.asc"),
        &DemOptions::default(),
    )
    .unwrap();
    assert_eq!((hf.nx, hf.ny), (321, 416));
    assert!((hf.dx - 0.99993681).abs() < 1e-8);
    assert!((hf.origin - DVec2::new(382249.79174463, 6354265.4322858)).length() < 1e-6);
    let (lo, hi) = hf.min_max();
    assert!(
        (16.0..17.0).contains(&lo) && (51.0..53.0).contains(&hi),
        "{lo} … {hi}"
    );
    // The first column of the top row is NoData in the file.
    assert!(hf.nodata[(hf.ny - 1) * hf.nx]);
    // The second value of the top row is 42.9475.
    assert_eq!(hf.z[(hf.ny - 1) * hf.nx + 1], 42.9475);
}

#[test]
fn zurich_geotiff_int16_with_nodata_tag() {
    let Some(d) = common::data_dir() else { return };
    let hf = read_dem(&d.join("terrain/zh_dem_25.tif"), &DemOptions::default()).unwrap();
    assert_eq!((hf.nx, hf.ny), (399, 366));
    assert_eq!((hf.dx, hf.dy), (25.0, 25.0));
    let (lo, hi) = hf.min_max();
    assert!(
        (390.0..400.0).contains(&lo) && (860.0..880.0).contains(&hi),
        "{lo} … {hi}"
    );
    // Tiepoint (677562.5, 253012.5) is the top-left corner.
    assert!((hf.origin.x - 677562.5).abs() < 1e-9);
    assert!((hf.origin.y + 366.0 * 25.0 - 253012.5).abs() < 1e-9);
}

#[test]
fn jacksboro_npz_in_metres() {
    let Some(d) = common::data_dir() else { return };
    let hf = read_dem(
        &d.join("terrain/jacksboro_fault_dem.npz"),
        &DemOptions::default(),
    )
    .unwrap();
    assert_eq!((hf.nx, hf.ny), (403, 344));
    let (lo, hi) = hf.min_max();
    assert_eq!((lo, hi), (236.0, 1076.0));
    // 3 arc-seconds: ≈ 74 m east–west at 36.6° N, ≈ 92 m north–south.
    assert!(
        (70.0..80.0).contains(&hf.dx) && (90.0..95.0).contains(&hf.dy),
        "{} × {}",
        hf.dx,
        hf.dy
    );
    assert!(!hf.has_nodata());
}

#[test]
fn sixteen_bit_png_with_height_scale() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("h.png");
    {
        let f = std::fs::File::create(&p).unwrap();
        let mut enc = png::Encoder::new(f, 3, 2);
        enc.set_color(png::ColorType::Grayscale);
        enc.set_depth(png::BitDepth::Sixteen);
        let mut w = enc.write_header().unwrap();
        // Row 0 (north): 0, 1000, 65535; row 1 (south): 10, 20, 30.
        let vals: [u16; 6] = [0, 1000, 65535, 10, 20, 30];
        let bytes: Vec<u8> = vals.iter().flat_map(|v| v.to_be_bytes()).collect();
        w.write_image_data(&bytes).unwrap();
    }
    let o = DemOptions {
        height_scale: Some(0.01),
        height_offset: Some(100.0),
        cell: Some(2.0),
        ..Default::default()
    };
    let hf = read_dem(&p, &o).unwrap();
    assert_eq!((hf.nx, hf.ny, hf.dx), (3, 2, 2.0));
    assert_eq!(hf.z[0], 100.1); // south-west
    assert_eq!(hf.z[3 + 2], 100.0 + 655.35); // north-east
    let e = read_dem(&p, &DemOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("height_scale"), "{e}");
}

#[test]
fn merewether_scene_loads_and_steps() {
    let Some(_) = common::data_dir() else { return };
    let s = common::scene("merewether.toml", &["time.fields=[]"]);
    assert_eq!(s.obstacles.len(), 60, "one polygon per house file");
    assert_eq!(s.gauges.len(), 5);
    assert_eq!(s.friction_zones.len(), 1);
    use freshet::backend::Backend;
    let mut b = freshet::cpu::CpuBackend::new(&s).unwrap();
    b.advance_to(5.0).unwrap();
    let st = b.stats().unwrap();
    assert!(st.active > 0 && st.nan_count == 0 && st.ledger_error <= 1e-6);
    // Q · t to within one particle's volume.
    assert!(
        (st.volume_in - 19.7 * 5.0).abs() <= 0.3 + 1e-9,
        "{}",
        st.volume_in
    );
}

fn f8(v: &[f64]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn write_npz(
    dir: &std::path::Path,
    name: &str,
    arrays: &[(&str, &str, Vec<u8>)],
) -> std::path::PathBuf {
    let files: Vec<(&str, Vec<u8>)> = arrays
        .iter()
        .map(|(n, shape, body)| (*n, common::npy("<f8", shape, body)))
        .collect();
    let p = dir.join(name);
    std::fs::write(&p, common::npz(&files)).unwrap();
    p
}

/// `.npz` files as other tools write them: the common `lon`/`lat` coordinate-vector layout (cell
/// centres, latitude north first or south first) and `x`/`y` in metres; an archive without a known
/// elevation array is refused with the arrays it holds.
#[test]
fn npz_with_coordinate_vectors_and_other_array_names() {
    let dir = tempfile::tempdir().unwrap();
    // Rows of 3 × 2 elevations; row 0 is the first latitude.
    let z = f8(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
    let lon = f8(&[10.0, 10.01, 10.02]);
    for (lat, north_first) in [(f8(&[45.01, 45.0]), true), (f8(&[45.0, 45.01]), false)] {
        let p = write_npz(
            dir.path(),
            "lonlat.npz",
            &[
                ("z", "(2, 3)", z.clone()),
                ("lon", "(3,)", lon.clone()),
                ("lat", "(2,)", lat),
            ],
        );
        let hf = read_dem(&p, &DemOptions::default()).unwrap();
        assert_eq!((hf.nx, hf.ny), (3, 2));
        // 0.01° at 45° N: 787 m east, 1106 m north.
        assert!(
            (hf.dx - 0.01 * 111_320.0 * 45.005f64.to_radians().cos()).abs() < 1.0,
            "{}",
            hf.dx
        );
        assert!((hf.dy - 1105.74).abs() < 0.1, "{}", hf.dy);
        // The south-west cell holds the first value of the southern row.
        let sw = if north_first { 4.0 } else { 1.0 };
        assert_eq!(hf.z[0], sw, "north first: {north_first}");
    }
    // Projected metres as x/y vectors: the origin is the corner of the first cell.
    let p = write_npz(
        dir.path(),
        "xy.npz",
        &[
            ("elevation", "(2, 3)", z.clone()),
            ("x", "(3,)", f8(&[1005.0, 1015.0, 1025.0])),
            ("y", "(2,)", f8(&[2005.0, 2015.0])),
        ],
    );
    let hf = read_dem(&p, &DemOptions::default()).unwrap();
    assert_eq!((hf.dx, hf.dy), (10.0, 10.0));
    assert!(
        (hf.origin - DVec2::new(1000.0, 2000.0)).length() < 1e-9,
        "{}",
        hf.origin
    );
    assert_eq!(
        hf.z[0], 1.0,
        "x and y increasing: row 0 is south, column 0 west"
    );
    // Both axes decreasing, and cells under 0.1 m that must not be taken for degrees: the
    // south-west cell is the last of the last row.
    let p = write_npz(
        dir.path(),
        "xy_reversed.npz",
        &[
            ("elevation", "(2, 3)", z.clone()),
            ("x", "(3,)", f8(&[0.25, 0.15, 0.05])),
            ("y", "(2,)", f8(&[0.15, 0.05])),
        ],
    );
    let hf = read_dem(&p, &DemOptions::default()).unwrap();
    assert!(
        (hf.dx - 0.1).abs() < 1e-12 && (hf.dy - 0.1).abs() < 1e-12,
        "{} {}",
        hf.dx,
        hf.dy
    );
    assert!(hf.origin.length() < 1e-12, "{}", hf.origin);
    assert_eq!(hf.z[0], 6.0);
    assert_eq!(hf.z[2], 4.0, "south-east: the first of the last row");
    assert_eq!(hf.z[5], 1.0, "north-east: the first value");
    // Refusals name the file and what was found.
    type Arrays<'a> = Vec<(&'a str, &'a str, Vec<u8>)>;
    let cases: Vec<(&str, Arrays, DemOptions, Vec<&str>)> = vec![
        (
            "unknown names",
            vec![
                ("topography", "(2, 3)", z.clone()),
                ("lon", "(3,)", lon.clone()),
            ],
            DemOptions::default(),
            vec!["no elevation array", "'lon', 'topography'", "terrain.array"],
        ),
        (
            "named array missing",
            vec![("z", "(2, 3)", z.clone())],
            DemOptions {
                array: Some("heights".into()),
                ..Default::default()
            },
            vec!["no array 'heights'", "'z'"],
        ),
        (
            "no geometry",
            vec![("z", "(2, 3)", z.clone())],
            DemOptions::default(),
            vec!["no grid geometry", "lon/lat"],
        ),
        (
            "uneven longitudes",
            vec![
                ("z", "(2, 3)", z.clone()),
                ("lon", "(3,)", f8(&[10.0, 10.01, 10.05])),
                ("lat", "(2,)", f8(&[45.0, 45.01])),
            ],
            DemOptions::default(),
            vec!["'lon' is not evenly spaced", "entries 0 and 1"],
        ),
        (
            "vector of the wrong length",
            vec![
                ("z", "(2, 3)", z.clone()),
                ("lon", "(3,)", lon.clone()),
                ("lat", "(3,)", f8(&[45.0, 45.01, 45.02])),
            ],
            DemOptions::default(),
            vec!["'lat' has shape [3]", "2 rows"],
        ),
    ];
    for (what, arrays, opts, said) in cases {
        let p = write_npz(dir.path(), "bad.npz", &arrays);
        let e = read_dem(&p, &opts).unwrap_err().to_string();
        assert!(e.contains("bad.npz"), "{what}: {e}");
        for s in said {
            assert!(e.contains(s), "{what}: '{s}' not in: {e}");
        }
    }
}
