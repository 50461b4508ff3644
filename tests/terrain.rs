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
