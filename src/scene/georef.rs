//! Where a terrain lies on the Earth: its coordinate reference system as far as the DEM said
//! (an EPSG code, a citation, a sidecar `.prj`), and the affine map from the scene's world
//! coordinates to that system's (the identity for projected DEMs; for a DEM given in degrees,
//! whose cells the reader turned into metres, the map back to degrees). Rasters a run writes
//! carry it, so they open in a GIS where the DEM does.

use glam::DVec2;

#[derive(Debug, Clone, PartialEq, Default)]
pub struct Georef {
    /// EPSG code of the coordinate system, when known.
    pub epsg: Option<u16>,
    /// Degrees of longitude and latitude (a geographic system) rather than a projection.
    pub geographic: bool,
    /// What the source called the system (GeoTIFF citation, `.prj` projection line).
    pub citation: Option<String>,
    /// The source's `.prj` text, copied beside every ESRI ASCII raster written from it.
    pub prj: Option<String>,
    /// Crs coordinates = `offset + scale ⊙ world`.
    pub offset: DVec2,
    pub scale: DVec2,
    /// The source GeoTIFF tied pixel centres (GTRasterTypeGeoKey = PixelIsPoint); the reader
    /// has already moved the corner by half a cell.
    pub source_pixel_is_point: bool,
}

impl Georef {
    /// A projected or geographic system whose coordinates are the scene's own.
    pub fn identity() -> Georef {
        Georef {
            scale: DVec2::ONE,
            ..Georef::default()
        }
    }

    /// World (scene) coordinates to the system's.
    pub fn to_crs(&self, world: DVec2) -> DVec2 {
        self.offset + self.scale * world
    }

    /// One line for logs and `run.json`.
    pub fn describe(&self) -> String {
        let mut s = match self.epsg {
            Some(c) => format!("EPSG:{c}"),
            None => "no EPSG code".to_string(),
        };
        if let Some(c) = &self.citation {
            s.push_str(&format!(" ({c})"));
        }
        s
    }
}

/// The EPSG code of an ESRI `.prj`: the old keyword form (`Projection UTM`, `Zone 56`, `Datum
/// WGS84`, `Yshift 10000000` for the southern hemisphere) or WKT (its last `AUTHORITY["EPSG",…]`
/// is the system's own; else a `WGS_1984_UTM_Zone_56S`-style name). `None` when it says neither.
pub fn epsg_from_prj(text: &str) -> Option<u16> {
    if text.contains('[') {
        if let Some(code) = root_epsg(text) {
            return Some(code);
        }
        // `TOWGS84[` is a datum shift, not the datum.
        let up = text
            .to_ascii_uppercase()
            .replace("TOWGS84", "")
            .replace([' ', '_'], "");
        let i = up.find("WGS1984UTMZONE").map(|i| i + 14).or_else(|| {
            up.contains("WGS84")
                .then(|| up.find("UTMZONE").map(|i| i + 7))
                .flatten()
        })?;
        let rest = &up[i..];
        let digits: String = rest.chars().take_while(|c| c.is_ascii_digit()).collect();
        let zone: u16 = digits.parse().ok()?;
        let hemi = rest[digits.len()..].chars().next()?;
        return utm_wgs84(zone, hemi == 'S');
    }
    let mut kv = std::collections::HashMap::new();
    for line in text.lines() {
        let mut it = line.split_whitespace();
        if let (Some(k), Some(v)) = (it.next(), it.next()) {
            kv.insert(k.to_ascii_lowercase(), v.to_ascii_uppercase());
        }
    }
    let datum = kv.get("datum").or_else(|| kv.get("spheroid"))?;
    if kv.get("projection").map(String::as_str) == Some("UTM") && datum == "WGS84" {
        let zone: u16 = kv.get("zone")?.parse().ok()?;
        let south = kv.get("yshift").and_then(|y| y.parse::<f64>().ok()) == Some(10_000_000.0);
        return utm_wgs84(zone, south);
    }
    if kv.get("projection").map(String::as_str) == Some("GEOGRAPHIC") && datum == "WGS84" {
        return Some(4326);
    }
    None
}

/// The `AUTHORITY["EPSG","…"]` of the WKT's root system itself (at bracket depth 1), not one of
/// its parts' (a unit's 9001, a datum's 6326).
fn root_epsg(wkt: &str) -> Option<u16> {
    let mut depth = 0usize;
    let bytes = wkt.as_bytes();
    for (i, &b) in bytes.iter().enumerate() {
        match b {
            b'[' | b'(' => depth += 1,
            b']' | b')' => depth = depth.saturating_sub(1),
            b'A' if depth == 1 && wkt[i..].starts_with("AUTHORITY[") => {
                let inner = &wkt[i + 10..];
                let inner = &inner[..inner.find(']')?];
                let mut parts = inner.split(',').map(|p| p.trim().trim_matches('"'));
                if parts.next()?.eq_ignore_ascii_case("EPSG") {
                    return parts.next()?.parse().ok();
                }
            }
            _ => {}
        }
    }
    None
}

fn utm_wgs84(zone: u16, south: bool) -> Option<u16> {
    (1..=60)
        .contains(&zone)
        .then(|| if south { 32700 } else { 32600 } + zone)
}

/// A one-line citation for a `.prj` (its `PROJCS["…"` name or its projection and zone lines).
pub fn citation_from_prj(text: &str) -> String {
    if let Some(rest) = text
        .split_once("PROJCS[\"")
        .or_else(|| text.split_once("GEOGCS[\""))
    {
        return rest.1.split('"').next().unwrap_or("").to_string();
    }
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .take(3)
        .map(|l| l.split_whitespace().collect::<Vec<_>>().join(" "))
        .collect::<Vec<_>>()
        .join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prj_forms_give_their_epsg_codes() {
        let old = "Projection    UTM\nZone          56\nDatum         WGS84\nZunits        NO\n\
                   Units         METERS\nSpheroid      WGS84\nXshift        500000\nYshift        10000000\nParameters\n";
        assert_eq!(epsg_from_prj(old), Some(32756));
        assert_eq!(epsg_from_prj(&old.replace("10000000", "0")), Some(32656));
        let wkt = r#"PROJCS["WGS 84 / UTM zone 33N",GEOGCS["WGS 84",AUTHORITY["EPSG","4326"]],UNIT["metre",1],AUTHORITY["EPSG","32633"]]"#;
        assert_eq!(epsg_from_prj(wkt), Some(32633));
        let esri = r#"PROJCS["WGS_1984_UTM_Zone_56S",GEOGCS["GCS_WGS_1984"]]"#;
        assert_eq!(epsg_from_prj(esri), Some(32756));
        assert_eq!(citation_from_prj(esri), "WGS_1984_UTM_Zone_56S");
        assert_eq!(epsg_from_prj("Projection LAMBERT\nDatum NAD27\n"), None);
        // A custom projection: the unit's and the datum's codes are not the system's.
        let custom = r#"PROJCS["custom",GEOGCS["GRS 1980",DATUM["ETRS89",SPHEROID["GRS 1980",6378137,298.25],TOWGS84[0,0,0],AUTHORITY["EPSG","6258"]]],UNIT["metre",1,AUTHORITY["EPSG","9001"]]]"#;
        assert_eq!(epsg_from_prj(custom), None);
        let esri_auth = r#"PROJCS["x",GEOGCS["y"],AUTHORITY["ESRI","102001"]]"#;
        assert_eq!(epsg_from_prj(esri_auth), None);
        assert_eq!(epsg_from_prj(""), None);
    }
}
