//! Gunnar Farnebäck's dense optic flow (polynomial expansion), in one dimension, on a ring of
//! pixels: what the paper's Turtlebots ran (OpenCV's `calcOpticalFlowFarneback` through
//! `opencv_apps`) on their panoramic line, written here without OpenCV.
//!
//! Each pixel's neighbourhood of both images is fitted, by least squares weighted with a
//! Gaussian applicability of σ = `poly_sigma` over ±`poly_n` pixels, with a quadratic
//! f(x) ≈ a·x² + b·x + c. If the second image is the first moved by d, a₂ = a₁ and
//! b₂ = b₁ − 2a₁d; so with a prior displacement d̃ (the second image's expansion taken at
//! x + d̃), A = (a₁ + a₂)/2 and Δb = (b₁ − b₂)/2 + A·d̃ give A·d = Δb, solved in the least-squares
//! sense over a box window of `window` pixels: d = Σ A·Δb / Σ A². This is iterated
//! `iterations` times and run coarse to fine over a pyramid of `levels` halvings, as OpenCV does
//! with `pyr_scale` = 0.5 (its `levels` counts the extra layers the same way).

use super::camera::{downsample, sample};

/// Farnebäck's settings; the defaults are `opencv_apps`' (OpenCV's `fback` sample): pyramid
/// scale 0.5, 3 levels, window 15, 3 iterations, poly_n 5, poly_sigma 1.2.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FarnebackParams {
    /// Extra pyramid layers, each half the previous (0: the image only).
    pub levels: usize,
    /// Width (pixels) of the box window the displacement is solved over.
    pub window: usize,
    /// Iterations per level.
    pub iterations: usize,
    /// Half-width (pixels) of the polynomial expansion's neighbourhood.
    pub poly_n: usize,
    /// σ (pixels) of the expansion's Gaussian applicability.
    pub poly_sigma: f64,
}

impl Default for FarnebackParams {
    fn default() -> Self {
        Self { levels: 3, window: 15, iterations: 3, poly_n: 5, poly_sigma: 1.2 }
    }
}

/// Filters that give a pixel's (b, a) of the weighted quadratic fit, as correlation kernels
/// over offsets −n..=n.
fn expansion_kernels(n: usize, sigma: f64) -> (Vec<f64>, Vec<f64>) {
    #[allow(clippy::cast_possible_wrap)] // n is a small neighbourhood size
    let offsets: Vec<f64> = (-(n as isize)..=n as isize).map(|i| i as f64).collect();
    let g: Vec<f64> = offsets.iter().map(|x| (-0.5 * x * x / (sigma * sigma)).exp()).collect();
    // Normal equations of the fit of (1, x, x²) with weights g; by symmetry the odd moments
    // vanish, so b decouples and (c, a) form a 2 × 2 system.
    let m = |p: i32| offsets.iter().zip(&g).map(|(x, w)| w * x.powi(p)).sum::<f64>();
    let (m0, m2, m4) = (m(0), m(2), m(4));
    let det = m0 * m4 - m2 * m2;
    let kb: Vec<f64> = offsets.iter().zip(&g).map(|(x, w)| w * x / m2).collect();
    // a = (m0·Σ g x² f − m2·Σ g f) / det
    let ka: Vec<f64> = offsets.iter().zip(&g).map(|(x, w)| w * (m0 * x * x - m2) / det).collect();
    (kb, ka)
}

/// Each pixel's (b, a) of the ring `image`.
fn expand(image: &[f64], kb: &[f64], ka: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let m = image.len();
    let n = kb.len() / 2;
    // The ring with n pixels of wrap-around on each side, so the taps need no modulo.
    let padded: Vec<f64> = (0..m + 2 * n).map(|i| image[(i + m * (n / m + 1) - n) % m]).collect();
    let mut b = Vec::with_capacity(m);
    let mut a = Vec::with_capacity(m);
    for window in padded.windows(2 * n + 1) {
        let (mut sb, mut sa) = (0.0, 0.0);
        for ((f, wb), wa) in window.iter().zip(kb).zip(ka) {
            sb += wb * f;
            sa += wa * f;
        }
        b.push(sb);
        a.push(sa);
    }
    (b, a)
}

/// Box sum over `window` pixels centred on each pixel of the ring (a running sum).
fn box_sum(values: &[f64], window: usize, out: &mut Vec<f64>) {
    let m = values.len();
    let half = (window.max(1) / 2).min(m.saturating_sub(1) / 2);
    out.clear();
    let mut acc: f64 = (0..=2 * half).map(|j| values[(m + j - half) % m]).sum();
    for k in 0..m {
        out.push(acc);
        acc += values[(k + half + 1) % m] - values[(k + m - half) % m];
    }
}

/// One image's polynomial expansion at every level of its pyramid, finest first: each pixel's
/// (b, a). A camera keeps its last frame's, which is the `prev` of the next flow it measures.
#[derive(Debug, Clone, PartialEq)]
pub struct Expansion {
    levels: Vec<(Vec<f64>, Vec<f64>)>,
}

impl Expansion {
    /// The expansion of the ring `image` under `params` (its levels, `poly_n`, `poly_sigma`): up
    /// to `levels` halvings, stopping before a level would hold fewer than 2·(`poly_n` + 1)
    /// pixels.
    #[must_use]
    pub fn new(image: &[f64], params: FarnebackParams) -> Self {
        let (kb, ka) = expansion_kernels(params.poly_n.max(1), params.poly_sigma.max(0.1));
        let mut levels = Vec::new();
        let mut level = image.to_vec();
        loop {
            levels.push(expand(&level, &kb, &ka));
            if levels.len() > params.levels || level.len() / 2 < 2 * (params.poly_n + 1) {
                return Self { levels };
            }
            level = downsample(&level);
        }
    }

    /// Pixels of the finest level.
    fn pixels(&self) -> usize {
        self.levels.first().map_or(0, |(b, _)| b.len())
    }
}

/// Flow (pixels per frame, towards higher indices) at every pixel of the ring from `prev` to
/// `next`; `NaN` where the window's Σ A² is too small to solve.
#[must_use]
pub fn farneback(prev: &[f64], next: &[f64], params: FarnebackParams) -> Vec<f64> {
    if prev.len() < 8 || next.len() != prev.len() {
        return vec![f64::NAN; prev.len()];
    }
    flow_between(&Expansion::new(prev, params), &Expansion::new(next, params), params)
}

/// [`farneback`] from the two images' expansions (made with the same `params`).
#[must_use]
pub fn flow_between(prev: &Expansion, next: &Expansion, params: FarnebackParams) -> Vec<f64> {
    let n = prev.pixels();
    if n < 8 || next.pixels() != n || next.levels.len() != prev.levels.len() {
        return vec![f64::NAN; n];
    }
    let mut flow = vec![0.0; prev.levels[prev.levels.len() - 1].0.len()];
    let mut solvable = vec![true; n];
    for (level, ((b1, a1), (b2, a2))) in prev.levels.iter().zip(&next.levels).enumerate().rev() {
        let m = b1.len();
        if flow.len() != m {
            // Coarse pixel j is centred on fine pixel 2j.
            flow = (0..m).map(|k| 2.0 * sample(&flow, k as f64 / 2.0)).collect();
        }
        let (mut aa, mut ab) = (vec![0.0; m], vec![0.0; m]);
        let (mut saa, mut sab) = (Vec::with_capacity(m), Vec::with_capacity(m));
        for _ in 0..params.iterations.max(1) {
            for k in 0..m {
                let x = k as f64 + flow[k];
                let (a2x, b2x) = (sample(a2, x), sample(b2, x));
                let a = 0.5 * (a1[k] + a2x);
                let db = 0.5 * (b1[k] - b2x) + a * flow[k];
                aa[k] = a * a;
                ab[k] = a * db;
            }
            box_sum(&aa, params.window, &mut saa);
            box_sum(&ab, params.window, &mut sab);
            for k in 0..m {
                // A tiny floor keeps a blank window from dividing by zero; such a window is
                // marked unsolvable at the finest level.
                let s = saa[k];
                if s > 1e-12 {
                    flow[k] = sab[k] / s;
                } else if level == 0 {
                    solvable[k] = false;
                }
            }
        }
    }
    flow.iter().zip(&solvable).map(|(&f, &ok)| if ok && f.is_finite() { f } else { f64::NAN }).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::TAU;

    /// A smooth textured ring of `n` pixels moved by `d` pixels (exact, from the continuous
    /// pattern).
    fn ring(n: usize, d: f64) -> Vec<f64> {
        (0..n)
            .map(|k| {
                let x = (k as f64 - d) / n as f64 * TAU;
                0.5 + 0.2 * (3.0 * x).sin() + 0.1 * (11.0 * x + 1.0).sin() + 0.05 * (23.0 * x + 2.0).cos()
            })
            .collect()
    }

    #[test]
    fn the_expansion_fits_a_quadratic_exactly() {
        let (kb, ka) = expansion_kernels(5, 1.2);
        // f(x) = 2 − 0.3 x + 0.05 x² around pixel 20 of a long enough line.
        let line: Vec<f64> = (0..64)
            .map(|k| {
                let x = k as f64 - 20.0;
                2.0 - 0.3 * x + 0.05 * x * x
            })
            .collect();
        let (b, a) = expand(&line, &kb, &ka);
        assert!((b[20] + 0.3).abs() < 1e-12 && (a[20] - 0.05).abs() < 1e-12, "b {} a {}", b[20], a[20]);
    }

    #[test]
    fn a_translated_ring_is_measured_at_its_displacement() {
        for (n, d) in [(360, 0.4), (360, -1.7), (720, 3.2), (1440, -6.5)] {
            let flow = farneback(&ring(n, 0.0), &ring(n, d), FarnebackParams::default());
            let finite: Vec<f64> = flow.iter().copied().filter(|f| f.is_finite()).collect();
            assert_eq!(finite.len(), n, "every pixel of a textured ring is solvable");
            let worst = finite.iter().map(|f| (f - d).abs()).fold(0.0, f64::max);
            let mean = finite.iter().sum::<f64>() / n as f64;
            assert!((mean - d).abs() < 0.02 * d.abs().max(1.0), "P {n} d {d}: mean {mean}");
            assert!(worst < 0.1 * d.abs().max(1.0), "P {n} d {d}: worst error {worst}");
        }
    }

    #[test]
    fn a_blank_ring_has_no_flow_to_measure() {
        let blank = vec![0.7; 128];
        assert!(farneback(&blank, &blank, FarnebackParams::default()).iter().all(|f| f.is_nan()));
    }
}
