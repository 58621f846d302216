//! WGS84 latitude / longitude to UTM metres (the transverse Mercator series of Snyder,
//! "Map Projections: A Working Manual", 1987, Eqs. 8-9 to 8-10), for Lanelet2 maps whose nodes
//! are in degrees while the inD tracks are in metres from a UTM origin.

const A: f64 = 6_378_137.0;
const F: f64 = 1.0 / 298.257_223_563;
const K0: f64 = 0.9996;

/// The UTM zone of a longitude (degrees), 1..=60.
pub fn zone(lon: f64) -> u32 {
    (((lon + 180.0) / 6.0).floor() as i64).rem_euclid(60) as u32 + 1
}

/// (easting, northing) in metres of (lat, lon) in degrees, in UTM zone `zone` (northern
/// hemisphere northings from the equator, southern ones from 10,000 km south of it).
pub fn project(lat: f64, lon: f64, zone: u32) -> [f64; 2] {
    let e2 = F * (2.0 - F);
    let ep2 = e2 / (1.0 - e2);
    let lon0 = (zone as f64 - 1.0) * 6.0 - 180.0 + 3.0;
    let (phi, lambda) = (lat.to_radians(), (lon - lon0).to_radians());
    let (s, c) = phi.sin_cos();
    let n = A / (1.0 - e2 * s * s).sqrt();
    let t = (s / c).powi(2);
    let cc = ep2 * c * c;
    let a = c * lambda;
    let (e4, e6) = (e2 * e2, e2 * e2 * e2);
    let m = A
        * ((1.0 - e2 / 4.0 - 3.0 * e4 / 64.0 - 5.0 * e6 / 256.0) * phi
            - (3.0 * e2 / 8.0 + 3.0 * e4 / 32.0 + 45.0 * e6 / 1024.0) * (2.0 * phi).sin()
            + (15.0 * e4 / 256.0 + 45.0 * e6 / 1024.0) * (4.0 * phi).sin()
            - (35.0 * e6 / 3072.0) * (6.0 * phi).sin());
    let x =
        K0 * n * (a + (1.0 - t + cc) * a.powi(3) / 6.0 + (5.0 - 18.0 * t + t * t + 72.0 * cc - 58.0 * ep2) * a.powi(5) / 120.0);
    let y = K0
        * (m + n
            * (s / c)
            * (a * a / 2.0
                + (5.0 - t + 9.0 * cc + 4.0 * cc * cc) * a.powi(4) / 24.0
                + (61.0 - 58.0 * t + t * t + 600.0 * cc - 330.0 * ep2) * a.powi(6) / 720.0));
    [x + 500_000.0, if lat < 0.0 { y + 10_000_000.0 } else { y }]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_central_meridian_maps_to_500_km_and_the_meridian_arc() {
        assert_eq!(zone(6.08), 32);
        assert_eq!(zone(-0.1), 30);
        let [x, y] = project(0.0, 9.0, 32);
        assert!((x - 500_000.0).abs() < 1e-6 && y.abs() < 1e-6);
        // The WGS84 meridian arc to 45° is 4,984,944.378 m; UTM scales it by 0.9996.
        let [x, y] = project(45.0, 9.0, 32);
        assert!((x - 500_000.0).abs() < 1e-6 && (y - 4_982_950.40).abs() < 0.05, "{y}");
        // Off the meridian: a thousandth of a degree of longitude at 50.78° N is ≈ 70.5 m (× k).
        let (p, q) = (project(50.78, 6.08, 32), project(50.78, 6.081, 32));
        assert!(((q[0] - p[0]) - 70.5).abs() < 0.5, "{}", q[0] - p[0]);
    }
}
