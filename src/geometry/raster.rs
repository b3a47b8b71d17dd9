//! Pixel grids: depth maps in metres, boolean masks, and the registration of depth into the
//! color camera's pixels.

use nalgebra::{Isometry3, Point3};
use rayon::prelude::*;

use super::Intrinsics;

/// A depth image in metres; 0 marks "no depth".
#[derive(Debug, Clone, PartialEq)]
pub struct DepthMap {
    pub width: u32,
    pub height: u32,
    pub data: Vec<f32>,
}

impl DepthMap {
    pub fn new(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            data: vec![0.0; width as usize * height as usize],
        }
    }

    #[inline]
    pub fn get(&self, x: u32, y: u32) -> f32 {
        self.data[y as usize * self.width as usize + x as usize]
    }

    #[inline]
    pub fn set(&mut self, x: u32, y: u32, v: f32) {
        let w = self.width as usize;
        self.data[y as usize * w + x as usize] = v;
    }

    /// Share of pixels with depth.
    pub fn valid_fraction(&self) -> f64 {
        if self.data.is_empty() {
            return 0.0;
        }
        self.data.iter().filter(|d| **d > 0.0).count() as f64 / self.data.len() as f64
    }
}

/// A mask on some pixel grid, row-major.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Mask {
    pub width: u32,
    pub height: u32,
    pub data: Vec<bool>,
}

impl Mask {
    pub fn new(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            data: vec![false; width as usize * height as usize],
        }
    }

    #[inline]
    pub fn get(&self, x: u32, y: u32) -> bool {
        self.data[y as usize * self.width as usize + x as usize]
    }

    pub fn count(&self) -> usize {
        self.data.iter().filter(|b| **b).count()
    }

    /// Bounding box [x0, y0, x1, y1] in pixel edges (x1, y1 exclusive), if any pixel is set.
    pub fn bbox(&self) -> Option<[u32; 4]> {
        let (mut x0, mut y0, mut x1, mut y1) = (u32::MAX, u32::MAX, 0, 0);
        for y in 0..self.height {
            for x in 0..self.width {
                if self.get(x, y) {
                    x0 = x0.min(x);
                    y0 = y0.min(y);
                    x1 = x1.max(x + 1);
                    y1 = y1.max(y + 1);
                }
            }
        }
        (x0 != u32::MAX).then_some([x0, y0, x1, y1])
    }

    /// Erosion by a square of radius `r` (Chebyshev distance), separable.
    pub fn erode(&self, r: u32) -> Mask {
        if r == 0 {
            return self.clone();
        }
        let (w, h) = (self.width as usize, self.height as usize);
        let r = r as usize;
        // Horizontal pass: a pixel survives if all within r along x are set.
        let mut tmp = vec![false; w * h];
        for y in 0..h {
            let row = &self.data[y * w..(y + 1) * w];
            let mut run = 0usize; // length of the run of set pixels ending at x
            let mut runs = vec![0usize; w];
            for x in 0..w {
                run = if row[x] { run + 1 } else { 0 };
                runs[x] = run;
            }
            for x in 0..w {
                let hi = x + r;
                tmp[y * w + x] = hi < w && runs[hi] > 2 * r;
            }
        }
        let mut out = vec![false; w * h];
        for x in 0..w {
            let mut run = 0usize;
            let mut runs = vec![0usize; h];
            for y in 0..h {
                run = if tmp[y * w + x] { run + 1 } else { 0 };
                runs[y] = run;
            }
            for y in 0..h {
                let hi = y + r;
                out[y * w + x] = hi < h && runs[hi] > 2 * r;
            }
        }
        Mask {
            width: self.width,
            height: self.height,
            data: out,
        }
    }

    pub fn touches_border(&self) -> bool {
        let (w, h) = (self.width, self.height);
        (0..w).any(|x| self.get(x, 0) || self.get(x, h - 1))
            || (0..h).any(|y| self.get(0, y) || self.get(w - 1, y))
    }
}

/// A mask kept as the part of it that is set: its bounding box within a larger grid. A
/// frame's target in color pixels is a small part of a large image; this keeps it small.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct PlacedMask {
    /// The full grid's size.
    pub width: u32,
    pub height: u32,
    /// Where the crop's first pixel lies in the full grid.
    pub x0: u32,
    pub y0: u32,
    pub crop: Mask,
}

impl PlacedMask {
    /// The mask cropped to its set pixels (an empty mask keeps no pixels).
    pub fn from_mask(mask: &Mask) -> Self {
        let (x0, y0, x1, y1) = match mask.bbox() {
            Some([x0, y0, x1, y1]) => (x0, y0, x1, y1),
            None => (0, 0, 0, 0),
        };
        let mut crop = Mask::new(x1 - x0, y1 - y0);
        for y in y0..y1 {
            let src = (y * mask.width + x0) as usize;
            let dst = ((y - y0) * crop.width) as usize;
            crop.data[dst..dst + crop.width as usize]
                .copy_from_slice(&mask.data[src..src + crop.width as usize]);
        }
        Self {
            width: mask.width,
            height: mask.height,
            x0,
            y0,
            crop,
        }
    }

    /// A mask of a window of a `width` x `height` grid whose first pixel lies at (x0, y0),
    /// cropped to its set pixels.
    pub fn from_window(window: &Mask, x0: u32, y0: u32, width: u32, height: u32) -> Self {
        let tight = Self::from_mask(window);
        let empty = tight.crop.width == 0 || tight.crop.height == 0;
        Self {
            width,
            height,
            x0: if empty { 0 } else { tight.x0 + x0 },
            y0: if empty { 0 } else { tight.y0 + y0 },
            crop: tight.crop,
        }
    }

    /// Whether pixel (x, y) of the full grid is set.
    #[inline]
    pub fn get(&self, x: u32, y: u32) -> bool {
        x >= self.x0
            && y >= self.y0
            && x - self.x0 < self.crop.width
            && y - self.y0 < self.crop.height
            && self.crop.get(x - self.x0, y - self.y0)
    }

    /// The full grid's [x0, x1) × [y0, y1) as a mask of its own.
    pub fn window(&self, x0: u32, y0: u32, x1: u32, y1: u32) -> Mask {
        let mut out = Mask::new(x1.saturating_sub(x0), y1.saturating_sub(y0));
        // The crop's rows and columns that fall inside the window.
        let (cx0, cx1) = (self.x0.max(x0), (self.x0 + self.crop.width).min(x1));
        let (cy0, cy1) = (self.y0.max(y0), (self.y0 + self.crop.height).min(y1));
        if cx0 >= cx1 {
            return out;
        }
        for y in cy0..cy1 {
            let src = ((y - self.y0) * self.crop.width + (cx0 - self.x0)) as usize;
            let dst = ((y - y0) * out.width + (cx0 - x0)) as usize;
            let n = (cx1 - cx0) as usize;
            out.data[dst..dst + n].copy_from_slice(&self.crop.data[src..src + n]);
        }
        out
    }

    /// The set pixels' box on the full grid, [x0, y0, x1, y1) (None when empty).
    pub fn bbox(&self) -> Option<[u32; 4]> {
        self.crop
            .bbox()
            .map(|[a, b, c, d]| [a + self.x0, b + self.y0, c + self.x0, d + self.y0])
    }

    /// The mask on the full grid.
    pub fn full(&self) -> Mask {
        let mut m = Mask::new(self.width, self.height);
        for y in 0..self.crop.height {
            let src = (y * self.crop.width) as usize;
            let dst = ((y + self.y0) * self.width + self.x0) as usize;
            m.data[dst..dst + self.crop.width as usize]
                .copy_from_slice(&self.crop.data[src..src + self.crop.width as usize]);
        }
        m
    }
}

pub fn dilate1(m: &Mask) -> Mask {
    let (w, h) = (m.width as i64, m.height as i64);
    let mut out = m.clone();
    for y in 0..h {
        for x in 0..w {
            if m.get(x as u32, y as u32) {
                continue;
            }
            out.data[(y * w + x) as usize] = (-1..=1).any(|dy| {
                (-1..=1).any(|dx| {
                    let (nx, ny) = (x + dx, y + dy);
                    nx >= 0 && ny >= 0 && nx < w && ny < h && m.get(nx as u32, ny as u32)
                })
            });
        }
    }
    out
}

/// 8-connected components of a mask, as pixel index lists.
pub fn components(m: &Mask) -> Vec<Vec<usize>> {
    let (w, h) = (m.width as usize, m.height as usize);
    let mut seen = vec![false; w * h];
    let mut out = Vec::new();
    let mut stack = Vec::new();
    for s in 0..w * h {
        if !m.data[s] || seen[s] {
            continue;
        }
        seen[s] = true;
        stack.push(s);
        let mut comp = Vec::new();
        while let Some(i) = stack.pop() {
            comp.push(i);
            let (x, y) = ((i % w) as i64, (i / w) as i64);
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let (nx, ny) = (x + dx, y + dy);
                    if nx >= 0 && ny >= 0 && (nx as usize) < w && (ny as usize) < h {
                        let j = ny as usize * w + nx as usize;
                        if m.data[j] && !seen[j] {
                            seen[j] = true;
                            stack.push(j);
                        }
                    }
                }
            }
        }
        out.push(comp);
    }
    out
}

/// A rectangle mask in color pixels (the ROI fallback).
pub fn rect_mask(width: u32, height: u32, r: &[f64; 4]) -> Mask {
    let mut m = Mask::new(width, height);
    let (x0, y0) = (r[0].max(0.0) as u32, r[1].max(0.0) as u32);
    let (x1, y1) = (
        (r[2].max(0.0) as u32).min(width),
        (r[3].max(0.0) as u32).min(height),
    );
    for y in y0..y1 {
        for x in x0..x1 {
            m.data[y as usize * width as usize + x as usize] = true;
        }
    }
    m
}

/// For two cameras that share their optical centre and axes: for each color pixel in
/// `columns` (`rows`), the depth pixel column (row) on the same ray, None where the ray leaves
/// the `depth_w` x `depth_h` depth image. The lookup depth registration and mask mapping use.
pub fn rays_into(
    color_k: &Intrinsics,
    depth_k: &Intrinsics,
    (depth_w, depth_h): (u32, u32),
    columns: std::ops::Range<u32>,
    rows: std::ops::Range<u32>,
) -> (Vec<Option<u32>>, Vec<Option<u32>>) {
    let axis = |r: std::ops::Range<u32>, c: f64, f: f64, dc: f64, df: f64, len: u32| {
        r.map(|u| {
            let d = (df * ((u as f64 - c) / f) + dc).round();
            (d >= 0.0 && d < len as f64).then_some(d as u32)
        })
        .collect()
    };
    (
        axis(
            columns, color_k.cx, color_k.fx, depth_k.cx, depth_k.fx, depth_w,
        ),
        axis(
            rows, color_k.cy, color_k.fy, depth_k.cy, depth_k.fy, depth_h,
        ),
    )
}

/// Depth re-sampled onto the color camera's pixel grid.
///
/// Without an extrinsic the two cameras are taken to share their optical centre and
/// orientation (Record3D; depth registered to color), so each color pixel looks up the depth
/// pixel on the same ray. With `color_from_depth` every depth pixel is back-projected, moved
/// into the color frame and splatted with a z-buffer; the result holds the depth along the
/// color camera's z axis.
pub fn register_depth(
    depth: &DepthMap,
    depth_k: &Intrinsics,
    color_k: &Intrinsics,
    color_from_depth: Option<&Isometry3<f64>>,
) -> DepthMap {
    let all = [0, 0, color_k.width, color_k.height];
    register_depth_in(depth, depth_k, color_k, color_from_depth, all)
}

/// [`register_depth`] filled only inside `window` = [x0, y0, x1, y1) of the color image (the
/// rest reads 0, no depth): inside it the values are those of the whole registration. A stage
/// that looks at one object's box pays for that box alone.
pub fn register_depth_in(
    depth: &DepthMap,
    depth_k: &Intrinsics,
    color_k: &Intrinsics,
    color_from_depth: Option<&Isometry3<f64>>,
    window: [u32; 4],
) -> DepthMap {
    let (w, h) = (color_k.width, color_k.height);
    let [wx0, wy0] = [window[0].min(w), window[1].min(h)];
    let [wx1, wy1] = [window[2].clamp(wx0, w), window[3].clamp(wy0, h)];
    let mut out = DepthMap::new(w, h);
    match color_from_depth {
        None => {
            let (col, row) = rays_into(
                color_k,
                depth_k,
                (depth.width, depth.height),
                wx0..wx1,
                wy0..wy1,
            );
            let dw = depth.width as usize;
            out.data
                .par_chunks_mut(w.max(1) as usize)
                .skip(wy0 as usize)
                .zip(&row)
                .for_each(|(dst, dv)| {
                    let Some(dv) = dv else { return };
                    let src = &depth.data[*dv as usize * dw..(*dv as usize + 1) * dw];
                    for (d, du) in dst[wx0 as usize..].iter_mut().zip(&col) {
                        if let Some(du) = du {
                            *d = src[*du as usize];
                        }
                    }
                });
        }
        Some(t) => {
            let footprint = ((color_k.fx / depth_k.fx).max(color_k.fy / depth_k.fy))
                .ceil()
                .clamp(1.0, 16.0) as i64;
            let half = footprint / 2;
            for dv in 0..depth.height {
                for du in 0..depth.width {
                    let z = depth.get(du, dv);
                    if z <= 0.0 {
                        continue;
                    }
                    let p = t * Point3::from(depth_k.back_project(du as f64, dv as f64, z as f64));
                    let Some((u, v)) = color_k.project(&p.coords) else {
                        continue;
                    };
                    let (u0, v0) = (u.round() as i64 - half, v.round() as i64 - half);
                    let zc = p.z as f32;
                    for y in v0..v0 + footprint {
                        for x in u0..u0 + footprint {
                            if x < wx0 as i64
                                || y < wy0 as i64
                                || x >= wx1 as i64
                                || y >= wy1 as i64
                            {
                                continue;
                            }
                            let cur = out.get(x as u32, y as u32);
                            if cur == 0.0 || zc < cur {
                                out.set(x as u32, y as u32, zc);
                            }
                        }
                    }
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Isometry3;

    fn k() -> Intrinsics {
        Intrinsics {
            width: 640,
            height: 480,
            fx: 500.0,
            fy: 500.0,
            cx: 319.5,
            cy: 239.5,
        }
    }

    #[test]
    fn registration_without_extrinsic_upsamples() {
        let depth_k = k().scaled_to(64, 48);
        let mut depth = DepthMap::new(64, 48);
        depth.set(32, 24, 1.5);
        let reg = register_depth(&depth, &depth_k, &k(), None);
        assert_eq!(reg.get(325, 245), 1.5);
        assert_eq!(reg.get(0, 0), 0.0);
    }

    #[test]
    fn registration_with_extrinsic_shifts_by_parallax() {
        // Depth camera 5 cm to the left of the color camera: a point at 1 m appears 25 px
        // further left in color than in depth.
        let mut depth = DepthMap::new(640, 480);
        depth.set(320, 240, 1.0);
        let t = Isometry3::translation(-0.05, 0.0, 0.0);
        let reg = register_depth(&depth, &k(), &k(), Some(&t));
        assert!((reg.get(295, 240) - 1.0).abs() < 1e-6);
    }

    #[test]
    fn a_window_of_the_registration_is_the_registration_there_and_empty_elsewhere() {
        let mut rng = crate::geometry::Rng::new(7);
        let depth_k = k().scaled_to(64, 48);
        let mut small = DepthMap::new(64, 48);
        let mut full = DepthMap::new(640, 480);
        for d in [&mut small, &mut full] {
            for z in d.data.iter_mut() {
                *z = if rng.f64() < 0.1 {
                    0.0
                } else {
                    0.5 + rng.f64() as f32
                };
            }
        }
        let t = Isometry3::translation(-0.03, 0.01, 0.0);
        let window = [101, 57, 333, 290];
        for (depth, dk, extr) in [(&small, depth_k, None), (&full, k(), Some(&t))] {
            let whole = register_depth(depth, &dk, &k(), extr);
            let part = register_depth_in(depth, &dk, &k(), extr, window);
            let mut filled = 0;
            for y in 0..480 {
                for x in 0..640 {
                    let inside = x >= window[0] && x < window[2] && y >= window[1] && y < window[3];
                    let want = if inside { whole.get(x, y) } else { 0.0 };
                    assert_eq!(
                        part.get(x, y),
                        want,
                        "({x}, {y}) extrinsic {}",
                        extr.is_some()
                    );
                    filled += usize::from(inside && want > 0.0);
                }
            }
            assert!(filled > 25_000, "{filled}");
        }
    }

    #[test]
    fn erosion_removes_r_pixels_per_side() {
        let mut m = Mask::new(20, 20);
        for y in 5..15 {
            for x in 2..18 {
                m.data[y * 20 + x] = true;
            }
        }
        let e = m.erode(2);
        assert_eq!(e.bbox(), Some([4, 7, 16, 13]));
        assert_eq!(m.erode(6).count(), 0);
    }

    #[test]
    fn a_window_of_a_placed_mask_is_the_same_window_of_the_full_mask() {
        let mut m = Mask::new(30, 20);
        for (x, y) in [(3, 4), (10, 4), (7, 15), (29, 19), (12, 9)] {
            m.data[y * 30 + x] = true;
        }
        let p = PlacedMask::from_mask(&m);
        assert_eq!(p.bbox(), m.bbox());
        for (x0, y0, x1, y1) in [
            (0, 0, 30, 20),
            (5, 2, 14, 16),
            (11, 8, 30, 20),
            (20, 0, 25, 3),
        ] {
            let w = p.window(x0, y0, x1, y1);
            assert_eq!((w.width, w.height), (x1 - x0, y1 - y0));
            for y in y0..y1 {
                for x in x0..x1 {
                    assert_eq!(
                        w.get(x - x0, y - y0),
                        m.get(x, y),
                        "({x}, {y}) in {x0},{y0}"
                    );
                }
            }
        }
    }

    #[test]
    fn a_placed_mask_is_the_same_mask() {
        let mut m = Mask::new(30, 20);
        for (x, y) in [(3, 4), (10, 4), (7, 15), (29, 19)] {
            m.data[y * 30 + x] = true;
        }
        let p = PlacedMask::from_mask(&m);
        assert_eq!((p.x0, p.y0, p.crop.width, p.crop.height), (3, 4, 27, 16));
        assert_eq!(p.full(), m);
        assert!(p.get(29, 19) && p.get(7, 15) && !p.get(0, 0) && !p.get(8, 15));
        let empty = PlacedMask::from_mask(&Mask::new(5, 5));
        assert_eq!(empty.full(), Mask::new(5, 5));
    }
}
