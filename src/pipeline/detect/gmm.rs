//! Gaussian mixtures of RGB colours, the colour models of the graph cut (as in GrabCut:
//! C. Rother, V. Kolmogorov and A. Blake, "GrabCut: Interactive Foreground Extraction using
//! Iterated Graph Cuts", SIGGRAPH 2004; five full-covariance components per model).
//!
//! Fitting is deterministic: the components start at luminance quantiles of the samples and
//! are refined by a few k-means passes; each component's covariance gets a floor of sensor
//! noise (a few grey levels), so that a flat region does not make a degenerate Gaussian.

/// Colour samples, 0–255 per channel.
pub type Rgb = [f64; 3];

/// Components per model (GrabCut's choice).
pub const COMPONENTS: usize = 5;

/// Variance added to each channel: sensor noise of about 2.5 grey levels.
const NOISE_VAR: f64 = 6.0;

/// At most this many samples are used for a fit (an even subsample of the rest).
const MAX_SAMPLES: usize = 12_000;

#[derive(Debug, Clone)]
struct Component {
    mean: Rgb,
    inv: [[f64; 3]; 3],
    /// ln(weight) − ½ ln((2π)³ det Σ).
    log_norm: f64,
}

/// A fitted mixture.
#[derive(Debug, Clone)]
pub struct Gmm {
    components: Vec<Component>,
}

impl Gmm {
    /// Fits up to [`COMPONENTS`] components to `samples`; None when there are too few samples
    /// to say anything (fewer than 8).
    pub fn fit(samples: &[Rgb]) -> Option<Gmm> {
        if samples.len() < 8 {
            return None;
        }
        let step = samples.len().div_ceil(MAX_SAMPLES);
        let pts: Vec<Rgb> = samples.iter().step_by(step).copied().collect();
        let k = COMPONENTS.min(pts.len() / 4).max(1);
        // Initial means: luminance quantiles.
        let mut by_lum: Vec<&Rgb> = pts.iter().collect();
        by_lum.sort_by(|a, b| (a[0] + a[1] + a[2]).total_cmp(&(b[0] + b[1] + b[2])));
        let mut means: Vec<Rgb> = (0..k)
            .map(|i| *by_lum[((2 * i + 1) * by_lum.len()) / (2 * k)])
            .collect();
        let mut assign = vec![0usize; pts.len()];
        for _ in 0..6 {
            for (a, p) in assign.iter_mut().zip(&pts) {
                *a = nearest(&means, p);
            }
            let mut sum = vec![[0.0; 3]; k];
            let mut n = vec![0usize; k];
            for (a, p) in assign.iter().zip(&pts) {
                for c in 0..3 {
                    sum[*a][c] += p[c];
                }
                n[*a] += 1;
            }
            for j in 0..k {
                if n[j] > 0 {
                    means[j] = [
                        sum[j][0] / n[j] as f64,
                        sum[j][1] / n[j] as f64,
                        sum[j][2] / n[j] as f64,
                    ];
                }
            }
        }
        let mut components = Vec::with_capacity(k);
        for (j, &m) in means.iter().enumerate().take(k) {
            let members: Vec<&Rgb> = pts
                .iter()
                .zip(&assign)
                .filter(|(_, a)| **a == j)
                .map(|(p, _)| p)
                .collect();
            if members.is_empty() {
                continue;
            }
            let mut cov = [[0.0; 3]; 3];
            for p in &members {
                let d = [p[0] - m[0], p[1] - m[1], p[2] - m[2]];
                for r in 0..3 {
                    for c in 0..3 {
                        cov[r][c] += d[r] * d[c];
                    }
                }
            }
            for (r, row) in cov.iter_mut().enumerate() {
                for v in row.iter_mut() {
                    *v /= members.len() as f64;
                }
                row[r] += NOISE_VAR;
            }
            let (inv, det) = invert3(&cov);
            let w = members.len() as f64 / pts.len() as f64;
            components.push(Component {
                mean: m,
                inv,
                log_norm: w.ln() - 0.5 * ((2.0 * std::f64::consts::PI).powi(3) * det).ln(),
            });
        }
        Some(Gmm { components })
    }

    /// −ln p(c): the cost, in nats, of explaining colour `c` by this model.
    pub fn cost(&self, c: &Rgb) -> f64 {
        let mut best = f64::NEG_INFINITY;
        let mut terms = [0.0; COMPONENTS];
        for (t, k) in terms.iter_mut().zip(&self.components) {
            let d = [c[0] - k.mean[0], c[1] - k.mean[1], c[2] - k.mean[2]];
            let mut q = 0.0;
            for r in 0..3 {
                for s in 0..3 {
                    q += d[r] * k.inv[r][s] * d[s];
                }
            }
            *t = k.log_norm - 0.5 * q;
            best = best.max(*t);
        }
        let n = self.components.len();
        let sum: f64 = terms[..n].iter().map(|t| (t - best).exp()).sum();
        -(best + sum.ln())
    }
}

fn nearest(means: &[Rgb], p: &Rgb) -> usize {
    let d2 = |m: &Rgb| (0..3).map(|c| (p[c] - m[c]).powi(2)).sum::<f64>();
    (0..means.len())
        .min_by(|a, b| d2(&means[*a]).total_cmp(&d2(&means[*b])))
        .unwrap_or(0)
}

/// The inverse and the determinant of a symmetric positive definite 3x3 matrix.
fn invert3(m: &[[f64; 3]; 3]) -> ([[f64; 3]; 3], f64) {
    let c00 = m[1][1] * m[2][2] - m[1][2] * m[2][1];
    let c01 = m[1][2] * m[2][0] - m[1][0] * m[2][2];
    let c02 = m[1][0] * m[2][1] - m[1][1] * m[2][0];
    let det = m[0][0] * c00 + m[0][1] * c01 + m[0][2] * c02;
    let det = det.max(1e-9);
    let inv = [
        [
            c00 / det,
            (m[0][2] * m[2][1] - m[0][1] * m[2][2]) / det,
            (m[0][1] * m[1][2] - m[0][2] * m[1][1]) / det,
        ],
        [
            c01 / det,
            (m[0][0] * m[2][2] - m[0][2] * m[2][0]) / det,
            (m[0][2] * m[1][0] - m[0][0] * m[1][2]) / det,
        ],
        [
            c02 / det,
            (m[0][1] * m[2][0] - m[0][0] * m[2][1]) / det,
            (m[0][0] * m[1][1] - m[0][1] * m[1][0]) / det,
        ],
    ];
    (inv, det)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Rng;

    fn cloud(centre: Rgb, spread: f64, n: usize, seed: u64) -> Vec<Rgb> {
        let mut rng = Rng::new(seed);
        (0..n)
            .map(|_| {
                [
                    centre[0] + spread * rng.normal(),
                    centre[1] + spread * rng.normal(),
                    centre[2] + spread * rng.normal(),
                ]
            })
            .collect()
    }

    #[test]
    fn each_model_explains_its_own_colours_best() {
        let wood = [
            cloud([150.0, 100.0, 60.0], 8.0, 900, 1),
            cloud([120.0, 80.0, 50.0], 6.0, 600, 2),
        ]
        .concat();
        let white = cloud([235.0, 235.0, 230.0], 5.0, 800, 3);
        let (bg, fg) = (Gmm::fit(&wood).unwrap(), Gmm::fit(&white).unwrap());
        for c in cloud([150.0, 100.0, 60.0], 8.0, 50, 4) {
            assert!(bg.cost(&c) < fg.cost(&c), "{c:?}");
        }
        for c in cloud([235.0, 235.0, 230.0], 5.0, 50, 5) {
            assert!(fg.cost(&c) < bg.cost(&c), "{c:?}");
        }
        // A single flat colour is still a proper density (the noise floor).
        let flat = vec![[10.0, 20.0, 30.0]; 100];
        let g = Gmm::fit(&flat).unwrap();
        assert!(g.cost(&[10.0, 20.0, 30.0]).is_finite());
        assert!(g.cost(&[10.0, 20.0, 30.0]) < g.cost(&[40.0, 20.0, 30.0]));
        assert!(Gmm::fit(&flat[..3]).is_none());
    }

    #[test]
    fn a_gaussian_has_the_textbook_density() {
        // One tight cluster: the cost at the mean is ½ ln((2π)³ det Σ) with Σ = (σ² + noise) I.
        let pts: Vec<Rgb> = cloud([100.0, 100.0, 100.0], 0.0, 40, 9);
        let g = Gmm::fit(&pts).unwrap();
        let var: f64 = NOISE_VAR;
        let expected = 0.5 * ((2.0 * std::f64::consts::PI).powi(3) * var.powi(3)).ln();
        assert!((g.cost(&[100.0, 100.0, 100.0]) - expected).abs() < 1e-9);
    }
}
