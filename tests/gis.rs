//! Flood rasters a GIS opens (issue 12): the GeoTIFFs a run writes carry the DEM's place and
//! coordinate system, read back through freshet's own reader and through the `tiff` crate
//! directly, and hold the ESRI ASCII raster's values cell for cell; the gauges are summarised
//! against their observations.

mod common;

use freshet::scene::dem::{read_asc, read_geotiff};
use std::path::{Path, PathBuf};
use std::process::Command;
use tiff::decoder::{Decoder, DecodingResult};
use tiff::tags::Tag;

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_freshet")
}

/// Runs `scene` (text) headless on the CPU in a temporary directory; returns the run directory.
fn run(dir: &Path, scene: &str, until: f64) -> PathBuf {
    let file = dir.join("scene.toml");
    std::fs::write(&file, scene).unwrap();
    let out = dir.join("out");
    let o = Command::new(bin())
        .args([
            "run",
            file.to_str().unwrap(),
            "--headless",
            "--backend",
            "cpu",
        ])
        .args([
            "--until",
            &until.to_string(),
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    common::only_run_dir(&out)
}

/// The GeoTIFF's georeferencing tags and its samples, read with the `tiff` crate alone.
struct RawTiff {
    size: (u32, u32),
    scale: Vec<f64>,
    tie: Vec<f64>,
    keys: Vec<u32>,
    nodata: String,
    data: Vec<f32>,
}

fn raw(path: &Path) -> RawTiff {
    let mut d = Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap())).unwrap();
    let f64s = |d: &mut Decoder<_>, t: u16| {
        d.find_tag(Tag::Unknown(t))
            .unwrap()
            .unwrap_or_else(|| panic!("{}: no tag {t}", path.display()))
            .into_f64_vec()
            .unwrap()
    };
    let scale = f64s(&mut d, 33550);
    let tie = f64s(&mut d, 33922);
    let keys = d
        .find_tag(Tag::Unknown(34735))
        .unwrap()
        .expect("GeoKeyDirectory")
        .into_u32_vec()
        .unwrap();
    let nodata = d
        .find_tag(Tag::Unknown(42113))
        .unwrap()
        .expect("GDAL_NODATA")
        .into_string()
        .unwrap();
    let size = d.dimensions().unwrap();
    let DecodingResult::F32(data) = d.read_image().unwrap() else {
        panic!("{}: not float32", path.display())
    };
    RawTiff {
        size,
        scale,
        tie,
        keys,
        nodata,
        data,
    }
}

/// GeoKey `id`'s value in a directory (values stored in the directory itself).
fn key(keys: &[u32], id: u32) -> Option<u32> {
    keys[4..]
        .chunks(4)
        .find(|k| k[0] == id && k[1] == 0)
        .map(|k| k[3])
}

/// Every cell of `tif` equals the `.asc` beside it (written as %.6e, so to 6 digits), NoData
/// where it is NoData; returns how many cells hold a value.
fn same_cells(tif: &Path) -> usize {
    let asc_path = tif.with_extension("asc");
    let text = std::fs::read_to_string(&asc_path).unwrap();
    let asc: Vec<f64> = text
        .lines()
        .skip(6)
        .flat_map(|l| l.split_whitespace().map(|v| v.parse::<f64>().unwrap()))
        .collect();
    let r = raw(tif);
    assert_eq!(asc.len(), r.data.len(), "{}", tif.display());
    let mut valued = 0;
    for (k, (&a, &t)) in asc.iter().zip(&r.data).enumerate() {
        if a == -9999.0 {
            assert_eq!(t, -9999.0, "{} cell {k}", tif.display());
        } else {
            valued += 1;
            assert!(
                (a - t as f64).abs() <= 1e-6 * a.abs().max(1e-30) + 1e-30,
                "{} cell {k}: asc {a}, tif {t}",
                tif.display()
            );
        }
    }
    valued
}

const MEREWETHER: &str = r#"
[terrain]
kind = "file"
path = "data:merewether/topography1.asc"
nodata = "wall"
[boundary]
north = "open"
east = "open"
[particles]
spacing = 4.0
[time]
end = 60.0
output_every = 5.0
[output]
reference_model = "TUFLOW"
[[inflow]]
region = { circle = [382265.0, 6354280.0, 10.0] }
discharge = 19.7
emit_depth = 0.3
[[gauge]]
name = "near"
at = [382275.0, 6354290.0]
observed_peak = 20.0
reference_peak = 20.1
[[gauge]]
name = "p1"
label = "point 1"
at = [382509.7135, 6354548.2208]
observed_peak = 18.38
"#;

#[test]
fn merewether_rasters_are_utm_56s_geotiffs_equal_to_their_ascii_twins() {
    let Some(_) = common::data_dir() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let run = run(tmp.path(), MEREWETHER, 60.0);
    let dem = read_asc(
        &common::data_dir()
            .unwrap()
            .join("merewether/topography1.asc"),
    )
    .unwrap();
    for stem in ["max_depth", "max_speed", "max_stage", "arrival_time"] {
        let tif = run.join(format!("{stem}.tif"));
        let r = raw(&tif);
        assert_eq!(r.size, (dem.nx as u32, dem.ny as u32), "{stem}");
        assert_eq!(&r.scale[..2], &[dem.dx, dem.dy], "{stem}");
        // Tied at the north-west corner of pixel (0, 0).
        assert_eq!(&r.tie[..3], &[0.0, 0.0, 0.0]);
        assert!((r.tie[3] - dem.origin.x).abs() < 1e-6, "{:?}", r.tie);
        assert!((r.tie[4] - (dem.origin.y + dem.ny as f64 * dem.dy)).abs() < 1e-6);
        assert_eq!(key(&r.keys, 1024), Some(1), "projected model");
        assert_eq!(key(&r.keys, 1025), Some(1), "PixelIsArea");
        assert_eq!(
            key(&r.keys, 3072),
            Some(32756),
            "UTM 56S from topography1.prj"
        );
        assert_eq!(r.nodata.trim_matches(char::from(0)), "-9999");
        assert!(same_cells(&tif) > 0, "{stem}: no cell holds a value");
        assert!(run.join(format!("{stem}.prj")).is_file());
        assert!(run.join(format!("{stem}.png")).is_file());
        // The project's own reader places it where the DEM is, in the DEM's system.
        let back = read_geotiff(&tif).unwrap();
        assert_eq!((back.nx, back.ny), (dem.nx, dem.ny));
        assert!((back.origin - dem.origin).length() < 1e-6);
        let g = back.georef.expect("georeferenced");
        assert_eq!(g.epsg, Some(32756));
        assert!(!g.source_pixel_is_point);
    }
    // Water has arrived near the inlet within the run, and not before it began.
    let arrival = read_geotiff(&run.join("arrival_time.tif")).unwrap();
    let wet: Vec<f64> = arrival
        .z
        .iter()
        .zip(&arrival.nodata)
        .filter(|(_, &nd)| !nd)
        .map(|(z, _)| *z)
        .collect();
    assert!(!wet.is_empty());
    assert!(wet.iter().all(|&t| (0.0..=60.0).contains(&t)), "{wet:?}");
    // The stage is the largest depth over the bed the model sees (the DEM smoothed over the
    // particles' support) wherever it has a value.
    let scene = freshet::scene::Scene::load(&tmp.path().join("scene.toml"), &[]).unwrap();
    let stage = read_geotiff(&run.join("max_stage.tif")).unwrap();
    let depth = read_geotiff(&run.join("max_depth.tif")).unwrap();
    let mut wet = 0;
    for k in 0..stage.z.len() {
        if !stage.nodata[k] {
            wet += 1;
            let ground = stage.z[k] - depth.z[k];
            let seen = scene.terrain.z[k];
            assert!(
                (ground - seen).abs() < 1e-4 * seen,
                "cell {k}: ground {ground} against {seen}"
            );
        }
    }
    assert!(wet > 100, "{wet} wet cells");
    // Gauges against their observations: the inlet gauge is wet, point 1 is still dry at 60 s
    // and reads its ground.
    let summary = std::fs::read_to_string(run.join("gauges_summary.csv")).unwrap();
    let rows: Vec<Vec<&str>> = summary.lines().map(|l| l.split(',').collect()).collect();
    assert_eq!(rows[0][0], "gauge");
    assert_eq!((rows[1][0], rows[1][3]), ("near", "true"), "{summary}");
    assert_eq!(
        (rows[2][0], rows[2][1], rows[2][3]),
        ("p1", "point 1", "false"),
        "{summary}"
    );
    assert_eq!(
        rows[2][4], rows[2][2],
        "a dry gauge reads its ground: {summary}"
    );
    let err: f64 = rows[1][8].parse().unwrap();
    let stage: f64 = rows[1][4].parse().unwrap();
    assert!((err - (stage - 20.0)).abs() < 1e-3, "{summary}");
    let report = std::fs::read_to_string(run.join("report.md")).unwrap();
    assert!(
        report.contains("MAE") && report.contains("TUFLOW at the same 1 gauges"),
        "{report}"
    );
    assert!(run.join("gauges_stage.png").is_file());
}

#[test]
fn zurich_geotiff_keeps_its_coordinate_system_and_depth_fields_can_be_geotiff() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let src = read_geotiff(&data.join("terrain/zh_dem_25.tif")).unwrap();
    let src_ref = src.georef.clone().expect("the Zürich DEM is a GeoTIFF");
    let scene = r#"
[terrain]
kind = "file"
path = "data:terrain/zh_dem_25.tif"
[particles]
spacing = 100.0
[time]
end = 30.0
output_every = 10.0
fields = [30.0]
[output]
format = "both"
[[water]]
region = { rect = [680000.0, 247000.0, 682000.0, 249000.0] }
depth = 20.0
"#;
    let tmp = tempfile::tempdir().unwrap();
    let run = run(tmp.path(), scene, 30.0);
    for f in ["fields/depth_30.tif", "max_depth.tif", "arrival_time.tif"] {
        let tif = run.join(f);
        assert!(same_cells(&tif) > 0, "{f}");
        let back = read_geotiff(&tif).unwrap();
        assert!((back.origin - src.origin).length() < 1e-6, "{f}");
        assert_eq!(
            (back.nx, back.ny, back.dx, back.dy),
            (src.nx, src.ny, src.dx, src.dy)
        );
        let g = back.georef.unwrap();
        assert_eq!(
            g.epsg, src_ref.epsg,
            "{f}: {g:?} against the source's {src_ref:?}"
        );
        assert_eq!(
            g.citation.is_some(),
            src_ref.citation.is_some(),
            "{f}: {g:?}"
        );
    }
    assert!(run.join("fields/depth_30.asc").is_file());
}

#[test]
fn a_pixel_is_point_geotiff_is_read_half_a_cell_up_and_left() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("point.tif");
    {
        let f = std::fs::File::create(&path).unwrap();
        let mut enc = tiff::encoder::TiffEncoder::new(f).unwrap();
        let mut img = enc
            .new_image::<tiff::encoder::colortype::Gray32Float>(3, 2)
            .unwrap();
        let e = img.encoder();
        e.write_tag(Tag::Unknown(33550), &[10.0f64, 10.0, 0.0][..])
            .unwrap();
        e.write_tag(
            Tag::Unknown(33922),
            &[0.0f64, 0.0, 0.0, 100.0, 200.0, 0.0][..],
        )
        .unwrap();
        e.write_tag(
            Tag::Unknown(34735),
            &[1u16, 1, 0, 2, 1024, 0, 1, 1, 1025, 0, 1, 2][..],
        )
        .unwrap();
        img.write_data(&[1.0f32, 2.0, 3.0, 4.0, 5.0, 6.0]).unwrap();
    }
    let hf = read_geotiff(&path).unwrap();
    assert_eq!(hf.origin, glam::DVec2::new(95.0, 185.0));
    assert!(hf.georef.unwrap().source_pixel_is_point);
    // The north row comes first in the file: row 0 (south) is 4, 5, 6.
    assert_eq!(&hf.z[..3], &[4.0, 5.0, 6.0]);
}

#[test]
fn a_dem_in_degrees_gives_rasters_in_wgs84_degrees() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let scene = r#"
[terrain]
kind = "file"
path = "data:terrain/jacksboro_fault_dem.npz"
[particles]
spacing = 400.0
[time]
end = 10.0
output_every = 5.0
[[water]]
region = { rect = [10000.0, 10000.0, 14000.0, 14000.0] }
depth = 5.0
"#;
    let tmp = tempfile::tempdir().unwrap();
    let run = run(tmp.path(), scene, 10.0);
    let r = raw(&run.join("max_depth.tif"));
    assert_eq!(key(&r.keys, 1024), Some(2), "geographic model");
    assert_eq!(key(&r.keys, 2048), Some(4326));
    // The archive's own degrees: 3 arc-second cells from (xmin, ymax).
    let npz = freshet::scene::dem::read_dem(
        &data.join("terrain/jacksboro_fault_dem.npz"),
        &Default::default(),
    )
    .unwrap();
    let g = npz.georef.unwrap();
    assert!(
        (r.scale[0] - g.scale.x * npz.dx).abs() < 1e-12,
        "{:?}",
        r.scale
    );
    assert!((r.scale[0] - 0.000833).abs() < 1e-5, "{:?}", r.scale);
    assert!(
        (r.tie[3] - g.offset.x).abs() < 1e-9 && (r.tie[3] + 84.414).abs() < 1e-2,
        "{:?}",
        r.tie
    );
    assert!((r.tie[4] - 36.733).abs() < 1e-3, "{:?}", r.tie);
    assert!((g.offset.y - 36.446).abs() < 1e-3, "the south edge: {g:?}");
    let asc = std::fs::read_to_string(run.join("max_depth.asc")).unwrap();
    assert!(asc.contains("xllcorner    -84.4"), "{}", &asc[..200]);
    assert!(same_cells(&run.join("max_depth.tif")) > 0);
}

#[test]
fn terrain_epsg_names_a_system_the_file_does_not_and_is_refused_against_one_it_does() {
    let Some(_) = common::data_dir() else { return };
    let here = Path::new(".");
    let water = "[[water]]\nregion = { rect = [-1e9, -1e9, 1e9, 1e9] }\nlevel = 20.0\n[particles]\nspacing = 200.0\n";
    let zurich = format!(
        "[terrain]\nkind = \"file\"\npath = \"data:terrain/zh_dem_25.tif\"\nepsg = 21781\n{water}"
    );
    let s = freshet::scene::Scene::from_text(&zurich, "z.toml", "z", here, &[]).unwrap();
    assert_eq!(s.terrain.georef.unwrap().epsg, Some(21781));
    let mere = format!("[terrain]\nkind = \"file\"\npath = \"data:merewether/topography1.asc\"\nepsg = 4326\n{water}");
    let e = freshet::scene::Scene::from_text(&mere, "m.toml", "m", here, &[]).unwrap_err();
    assert_eq!(e.exit_code(), 2);
    let msg = e.to_string();
    assert!(
        msg.contains("m.toml:4") && msg.contains("EPSG:32756"),
        "{msg}"
    );
}

#[test]
fn a_dem_in_degrees_that_no_reader_converts_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let dem = tmp.path().join("deg.asc");
    std::fs::write(
        &dem,
        "ncols 3\nnrows 3\nxllcorner 150.0\nyllcorner -33.0\ncellsize 0.001\n1 2 3\n4 5 6\n7 8 9\n",
    )
    .unwrap();
    std::fs::write(
        tmp.path().join("deg.prj"),
        "Projection GEOGRAPHIC\nDatum WGS84\nUnits DD\n",
    )
    .unwrap();
    let scene = "[terrain]\nkind = \"file\"\npath = \"deg.asc\"\n[[water]]\nregion = { rect = [-1e9, -1e9, 1e9, 1e9] }\ndepth = 1.0\n";
    let e = freshet::scene::Scene::from_text(scene, "d.toml", "d", tmp.path(), &[]).unwrap_err();
    assert_eq!(e.exit_code(), 2);
    let msg = e.to_string();
    assert!(
        msg.contains("d.toml:3") && msg.contains("degrees") && msg.contains("EPSG:4326"),
        "{msg}"
    );
}
