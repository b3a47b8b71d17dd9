//! Builds Record3D `.r3d` archives for tests and benchmarks (a zip of `metadata`,
//! `rgbd/{i}.jpg`, LZFSE-compressed `rgbd/{i}.depth` and `rgbd/{i}.conf`).
#![allow(dead_code)]

use std::io::Write;
use std::path::Path;

pub struct R3dFrame {
    pub jpeg: Vec<u8>,
    /// dw * dh metres, NaN = no depth.
    pub depth: Vec<f32>,
    /// dw * dh confidences 0/1/2, or none.
    pub conf: Option<Vec<u8>>,
    /// qx, qy, qz, qw, px, py, pz (ARKit camera-to-world).
    pub pose: Option<[f64; 7]>,
    /// fx, fy, cx, cy at the RGB resolution.
    pub coeffs: Option<[f64; 4]>,
    pub timestamp: f64,
    /// Stored instead of the encoded depth (damaged data).
    pub depth_blob: Option<Vec<u8>>,
}

pub struct R3dSpec {
    pub w: u32,
    pub h: u32,
    pub dw: u32,
    pub dh: u32,
    /// Column-major [fx, 0, 0, 0, fy, 0, cx, cy, 1].
    pub k: [f64; 9],
    pub fps: f64,
    pub frames: Vec<R3dFrame>,
    /// Extra entries (name, bytes), e.g. to test hostile archives.
    pub extra: Vec<(String, Vec<u8>)>,
    /// Replaces the metadata JSON.
    pub metadata: Option<String>,
}

pub fn lzfse(data: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    lzfse_rust::encode_bytes(data, &mut out).expect("lzfse encoding");
    out
}

pub fn metadata_json(spec: &R3dSpec) -> String {
    let poses: Vec<Vec<f64>> = spec
        .frames
        .iter()
        .filter_map(|f| f.pose.map(|p| p.to_vec()))
        .collect();
    let coeffs: Vec<Vec<f64>> = spec
        .frames
        .iter()
        .filter_map(|f| f.coeffs.map(|c| c.to_vec()))
        .collect();
    let mut m = serde_json::json!({
        "w": spec.w, "h": spec.h, "dw": spec.dw, "dh": spec.dh,
        "K": spec.k, "fps": spec.fps,
        "frameTimestamps": spec.frames.iter().map(|f| f.timestamp).collect::<Vec<_>>(),
        "initPose": [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
        "cameraType": 1,
    });
    if !poses.is_empty() {
        m["poses"] = serde_json::json!(poses);
    }
    if !coeffs.is_empty() {
        m["perFrameIntrinsicCoeffs"] = serde_json::json!(coeffs);
    }
    m.to_string()
}

pub fn write_r3d(path: &Path, spec: &R3dSpec) {
    let file = std::fs::File::create(path).unwrap();
    let mut z = zip::ZipWriter::new(file);
    let opts =
        zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    let meta = spec.metadata.clone().unwrap_or_else(|| metadata_json(spec));
    z.start_file("metadata", opts).unwrap();
    z.write_all(meta.as_bytes()).unwrap();
    for (i, f) in spec.frames.iter().enumerate() {
        z.start_file(format!("rgbd/{i}.jpg"), opts).unwrap();
        z.write_all(&f.jpeg).unwrap();
        let raw: Vec<u8> = f.depth.iter().flat_map(|d| d.to_le_bytes()).collect();
        z.start_file(format!("rgbd/{i}.depth"), opts).unwrap();
        z.write_all(&f.depth_blob.clone().unwrap_or_else(|| lzfse(&raw)))
            .unwrap();
        if let Some(c) = &f.conf {
            z.start_file(format!("rgbd/{i}.conf"), opts).unwrap();
            z.write_all(&lzfse(c)).unwrap();
        }
    }
    for (name, bytes) in &spec.extra {
        z.start_file(name.as_str(), opts).unwrap();
        z.write_all(bytes).unwrap();
    }
    z.finish().unwrap();
}
