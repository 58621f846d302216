//! Small files in the official inD layout (tracks, meta data, a Lanelet2 map) and a plain
//! pedestrian table, written for the tests.

use parkdiffusion::formats::utm;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

pub const LAT0: f64 = 50.7825;
pub const LON0: f64 = 6.0698;

/// A Lanelet2 map near (LAT0, LON0): a dashed thin line, a curbstone, a virtual line and one
/// lanelet between the first two.
pub fn osm() -> String {
    let node = |id: i32, dlat: f64, dlon: f64| format!("  <node id=\"{id}\" lat=\"{}\" lon=\"{}\"/>\n", LAT0 + dlat, LON0 + dlon);
    let mut s = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<osm version=\"0.6\" generator=\"test\">\n");
    for (i, dlon) in [-0.0004, 0.0, 0.0004].iter().enumerate() {
        s += &node(-(i as i32) - 1, 0.00005, *dlon);
        s += &node(-(i as i32) - 11, -0.00005, *dlon);
        s += &node(-(i as i32) - 21, 0.0002, *dlon);
    }
    let way = |id: i32, nodes: [i32; 3], tags: &str| {
        let nd: String = nodes.iter().map(|n| format!("    <nd ref=\"{n}\"/>\n")).collect();
        format!("  <way id=\"{id}\">\n{nd}{tags}  </way>\n")
    };
    s += &way(100, [-1, -2, -3], "    <tag k=\"type\" v=\"line_thin\"/>\n    <tag k=\"subtype\" v=\"dashed\"/>\n");
    s += &way(101, [-11, -12, -13], "    <tag k=\"type\" v=\"curbstone\"/>\n    <tag k=\"subtype\" v=\"high\"/>\n");
    s += &way(102, [-21, -22, -23], "    <tag k=\"type\" v=\"virtual\"/>\n");
    s += "  <relation id=\"200\">\n    <member type=\"way\" ref=\"100\" role=\"left\"/>\n    <member type=\"way\" ref=\"101\" role=\"right\"/>\n    <tag k=\"type\" v=\"lanelet\"/>\n  </relation>\n</osm>\n";
    s
}

/// An inD recording `id` at location 1: a car, a truck, a pedestrian and a cyclist crossing the
/// frame in straight lines at 25 Hz for 30 s; the car reverses.
pub fn write_ind(data: &Path, id: &str) {
    let frames = 750;
    let origin = utm::project(LAT0, LON0, 32);
    let meta = format!(
        "recordingId,locationId,frameRate,speedLimit,weekday,startTime,duration,numTracks,numVehicles,numVRUs,latLocation,lonLocation,xUtmOrigin,yUtmOrigin,orthoPxToMeter\n{},1,25,13.89,Tuesday,8,{},4,2,2,{LAT0},{LON0},{},{},0.0126\n",
        id.parse::<u32>().unwrap(),
        frames as f64 / 25.0,
        origin[0],
        origin[1]
    );
    std::fs::write(data.join(format!("{id}_recordingMeta.csv")), meta).unwrap();
    // class, width, length, start, velocity, heading (degrees)
    let agents = [
        ("car", 1.8, 4.5, [-20.0f64, -2.0], [-2.0f64, 0.0], 0.0),
        ("truck_bus", 2.5, 9.0, [20.0, 2.0], [-3.0, 0.0], 180.0),
        ("pedestrian", 0.0, 0.0, [0.0, -15.0], [0.0, 1.2], 90.0),
        ("bicycle", 0.0, 0.0, [-15.0, 5.0], [4.0, 0.5], 7.125),
    ];
    let mut tracks_meta = String::from("recordingId,trackId,initialFrame,finalFrame,numFrames,width,length,class\n");
    let mut tracks = String::from(
        "recordingId,trackId,frame,trackLifetime,xCenter,yCenter,heading,width,length,xVelocity,yVelocity,xAcceleration,yAcceleration,lonVelocity,latVelocity,lonAcceleration,latAcceleration\n",
    );
    for (k, (class, w, l, p, v, h)) in agents.iter().enumerate() {
        writeln!(tracks_meta, "{},{k},0,{},{frames},{w},{l},{class}", id.parse::<u32>().unwrap(), frames - 1).unwrap();
        let lon = if k == 0 { -2.0 } else { v[0].hypot(v[1]) };
        for f in 0..frames {
            let t = f as f64 / 25.0;
            let (x, y) = (p[0] + v[0] * t, p[1] + v[1] * t);
            writeln!(
                tracks,
                "{},{k},{f},{f},{x:.4},{y:.4},{h},{w},{l},{},{},0,0,{lon},0,0,0",
                id.parse::<u32>().unwrap(),
                v[0],
                v[1]
            )
            .unwrap();
        }
    }
    std::fs::write(data.join(format!("{id}_tracksMeta.csv")), tracks_meta).unwrap();
    std::fs::write(data.join(format!("{id}_tracks.csv")), tracks).unwrap();
}

/// The official layout: `data/XX_*.csv` beside `maps/lanelets/01_bendplatz/location1.osm`.
pub fn ind_dataset(root: &Path) -> PathBuf {
    let data = root.join("data");
    std::fs::create_dir_all(&data).unwrap();
    write_ind(&data, "07");
    write_ind(&data, "08");
    let maps = root.join("maps/lanelets/01_bendplatz");
    std::fs::create_dir_all(&maps).unwrap();
    std::fs::write(maps.join("location1.osm"), osm()).unwrap();
    data
}

/// A pedestrian table: frame ids stepping by 10, four walkers, one of them missing for a while.
pub fn write_table(file: &Path) {
    let mut s = String::new();
    for f in 0..60u32 {
        for a in 0..4u32 {
            if a == 3 && (30..35).contains(&f) {
                continue;
            }
            let t = f as f64 * 0.4;
            let (x, y) = (a as f64 * 2.0 + 0.5 * t, 1.3 * t - a as f64);
            writeln!(s, "{}\t{}\t{x:.3}\t{y:.3}", f * 10, a + 1).unwrap();
        }
    }
    std::fs::write(file, s).unwrap();
}
