//! Voxel grids aligned with an object on its support plane.

use nalgebra::Vector3;

/// A voxel grid aligned with the object: axis 0 along the footprint's length, axis 1 along
/// its width, axis 2 up from the support plane.
#[derive(Debug, Clone, PartialEq)]
pub struct VoxelGrid {
    /// World position of voxel (0, 0, 0)'s corner.
    pub origin: [f64; 3],
    pub axes: [[f64; 3]; 3],
    pub voxel_m: f64,
    pub dims: [usize; 3],
    pub occupied: Vec<bool>,
}

impl VoxelGrid {
    #[inline]
    pub fn index(&self, i: usize, j: usize, k: usize) -> usize {
        (k * self.dims[1] + j) * self.dims[0] + i
    }

    #[inline]
    pub fn get(&self, i: usize, j: usize, k: usize) -> bool {
        self.occupied[self.index(i, j, k)]
    }

    pub fn centre(&self, i: usize, j: usize, k: usize) -> Vector3<f64> {
        let o = Vector3::from(self.origin);
        let s = self.voxel_m;
        o + Vector3::from(self.axes[0]) * ((i as f64 + 0.5) * s)
            + Vector3::from(self.axes[1]) * ((j as f64 + 0.5) * s)
            + Vector3::from(self.axes[2]) * ((k as f64 + 0.5) * s)
    }

    /// Whether an occupied voxel lies within `margin` voxels of world point `p`.
    pub fn holds(&self, p: &Vector3<f64>, margin: usize) -> bool {
        let d = p - Vector3::from(self.origin);
        let idx = |a: usize| (d.dot(&Vector3::from(self.axes[a])) / self.voxel_m).floor();
        let (i, j, k) = (idx(0), idx(1), idx(2));
        let m = margin as f64;
        let range = |c: f64, n: usize| {
            let lo = (c - m).max(0.0);
            let hi = (c + m).min(n as f64 - 1.0);
            (lo <= hi).then_some(lo as usize..=hi as usize)
        };
        let (Some(ri), Some(rj), Some(rk)) = (
            range(i, self.dims[0]),
            range(j, self.dims[1]),
            range(k, self.dims[2]),
        ) else {
            return false;
        };
        rk.into_iter()
            .any(|k| rj.clone().any(|j| ri.clone().any(|i| self.get(i, j, k))))
    }

    pub fn count(&self) -> usize {
        self.occupied.iter().filter(|b| **b).count()
    }

    /// Occupied voxels with an empty face neighbour (what a point view should show).
    pub fn surface(&self) -> Vec<[f32; 3]> {
        let [nx, ny, nz] = self.dims;
        let mut out = Vec::new();
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    if !self.get(i, j, k) {
                        continue;
                    }
                    let edge =
                        i == 0 || j == 0 || k == 0 || i + 1 == nx || j + 1 == ny || k + 1 == nz;
                    let open = edge
                        || !self.get(i - 1, j, k)
                        || !self.get(i + 1, j, k)
                        || !self.get(i, j - 1, k)
                        || !self.get(i, j + 1, k)
                        || !self.get(i, j, k - 1)
                        || !self.get(i, j, k + 1);
                    if open {
                        let c = self.centre(i, j, k);
                        out.push([c.x as f32, c.y as f32, c.z as f32]);
                    }
                }
            }
        }
        out
    }

    /// Fills the holes of every horizontal slice (cells not reachable from the slice border).
    pub fn fill_slices(&mut self) {
        let [nx, ny, nz] = self.dims;
        let mut outside = vec![false; nx * ny];
        let mut stack = Vec::new();
        for k in 0..nz {
            outside.iter_mut().for_each(|o| *o = false);
            for j in 0..ny {
                for i in 0..nx {
                    let border = i == 0 || j == 0 || i + 1 == nx || j + 1 == ny;
                    if border && !self.get(i, j, k) && !outside[j * nx + i] {
                        outside[j * nx + i] = true;
                        stack.push((i, j));
                    }
                }
            }
            while let Some((i, j)) = stack.pop() {
                let mut visit = |a: usize, b: usize| {
                    if !self.occupied[self.index(a, b, k)] && !outside[b * nx + a] {
                        outside[b * nx + a] = true;
                        stack.push((a, b));
                    }
                };
                if i > 0 {
                    visit(i - 1, j);
                }
                if i + 1 < nx {
                    visit(i + 1, j);
                }
                if j > 0 {
                    visit(i, j - 1);
                }
                if j + 1 < ny {
                    visit(i, j + 1);
                }
            }
            for j in 0..ny {
                for i in 0..nx {
                    if !outside[j * nx + i] {
                        let idx = self.index(i, j, k);
                        self.occupied[idx] = true;
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_grid_holds_the_points_near_its_occupied_voxels_only() {
        // A 4 x 4 x 4 grid of 1 cm voxels at (1, 0, 0), with voxel (1, 2, 3) occupied.
        let mut g = VoxelGrid {
            origin: [1.0, 0.0, 0.0],
            axes: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            voxel_m: 0.01,
            dims: [4, 4, 4],
            occupied: vec![false; 64],
        };
        let i = g.index(1, 2, 3);
        g.occupied[i] = true;
        let inside = Vector3::new(1.015, 0.025, 0.035);
        assert!(g.holds(&inside, 0));
        // One voxel away: held with a margin of one, not without.
        let beside = Vector3::new(1.025, 0.025, 0.035);
        assert!(!g.holds(&beside, 0));
        assert!(g.holds(&beside, 1));
        // Outside the grid altogether.
        assert!(!g.holds(&Vector3::new(0.5, 0.025, 0.035), 1));
        assert!(!g.holds(&Vector3::new(1.015, 0.025, 0.5), 1));
    }
}
