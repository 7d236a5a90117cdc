//! Statistics for claims over trials or seeds: means with 95 % intervals (Student's t) and
//! Welch's test of "A more than B". Pure functions, no dependencies: the t distribution through
//! the regularised incomplete beta function (Lentz's continued fraction).

/// Significance level of every test in the claims table.
pub const ALPHA: f64 = 0.05;

/// A mean with its 95 % confidence interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Interval {
    pub mean: f64,
    pub lo: f64,
    pub hi: f64,
    pub n: usize,
}

impl std::fmt::Display for Interval {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let p = f.precision().unwrap_or(3);
        write!(f, "{:.p$} [{:.p$}, {:.p$}]", self.mean, self.lo, self.hi)
    }
}

/// Welch's t test of mean(a) > mean(b): t, the Welch–Satterthwaite degrees of freedom, and the
/// one-sided p value (p of mean(b) > mean(a) is 1 − p).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Welch {
    pub t: f64,
    pub df: f64,
    pub p_greater: f64,
}

/// What a comparison says about "A more than B" at [`ALPHA`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    Holds,
    Fails,
    NotDistinguishable,
}

#[must_use]
pub fn mean(xs: &[f64]) -> f64 {
    xs.iter().sum::<f64>() / xs.len() as f64
}

/// Sample variance (n − 1).
#[must_use]
pub fn variance(xs: &[f64]) -> f64 {
    let m = mean(xs);
    xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (xs.len() as f64 - 1.0)
}

/// ln Γ(x), Lanczos (g = 7, 9 terms), |error| < 1e-13 for x > 0.
fn ln_gamma(x: f64) -> f64 {
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        return (std::f64::consts::PI / (std::f64::consts::PI * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let t = x + 7.5;
    let s = C[1..].iter().enumerate().fold(C[0], |s, (i, c)| s + c / (x + i as f64 + 1.0));
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + s.ln()
}

/// The regularised incomplete beta function I_x(a, b).
fn beta_inc(a: f64, b: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let front = (ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * x.ln() + b * (1.0 - x).ln()).exp();
    // The continued fraction converges fast for x < (a + 1)/(a + b + 2); use symmetry otherwise.
    if x > (a + 1.0) / (a + b + 2.0) {
        return 1.0 - beta_inc(b, a, 1.0 - x);
    }
    let tiny = 1e-300;
    let (mut c, mut d) = (1.0, 1.0 - (a + b) * x / (a + 1.0));
    d = 1.0 / if d.abs() < tiny { tiny } else { d };
    let mut f = d;
    for m in 1..300 {
        let m = f64::from(m);
        for num in [
            m * (b - m) * x / ((a + 2.0 * m - 1.0) * (a + 2.0 * m)),
            -(a + m) * (a + b + m) * x / ((a + 2.0 * m) * (a + 2.0 * m + 1.0)),
        ] {
            d = 1.0 + num * d;
            d = 1.0 / if d.abs() < tiny { tiny } else { d };
            c = 1.0 + num / c;
            if c.abs() < tiny {
                c = tiny;
            }
            f *= c * d;
        }
        if (c * d - 1.0).abs() < 1e-15 {
            break;
        }
    }
    front * f / a
}

/// P(T ≤ t) for Student's t with `df` degrees of freedom.
#[must_use]
pub fn t_cdf(t: f64, df: f64) -> f64 {
    let tail = 0.5 * beta_inc(0.5 * df, 0.5, df / (df + t * t));
    if t >= 0.0 { 1.0 - tail } else { tail }
}

/// The t with P(T ≤ t) = p (bisection: 200 halvings of [−1e6, 1e6]).
#[must_use]
pub fn t_quantile(p: f64, df: f64) -> f64 {
    let (mut lo, mut hi) = (-1e6, 1e6);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if t_cdf(mid, df) < p { lo = mid } else { hi = mid }
    }
    0.5 * (lo + hi)
}

/// The mean of `xs` and its 95 % interval; the interval is the mean itself for one sample.
#[must_use]
pub fn interval(xs: &[f64]) -> Interval {
    let n = xs.len();
    let m = mean(xs);
    if n < 2 {
        return Interval { mean: m, lo: m, hi: m, n };
    }
    let half = t_quantile(0.975, n as f64 - 1.0) * (variance(xs) / n as f64).sqrt();
    Interval { mean: m, lo: m - half, hi: m + half, n }
}

/// Welch's test of mean(a) > mean(b); both need at least two samples.
#[must_use]
pub fn welch(a: &[f64], b: &[f64]) -> Welch {
    let (na, nb) = (a.len() as f64, b.len() as f64);
    let (va, vb) = (variance(a) / na, variance(b) / nb);
    let se = (va + vb).sqrt();
    let diff = mean(a) - mean(b);
    if se == 0.0 {
        let p = if diff > 0.0 {
            0.0
        } else if diff < 0.0 {
            1.0
        } else {
            0.5
        };
        return Welch { t: diff.signum() * f64::INFINITY, df: na + nb - 2.0, p_greater: p };
    }
    let t = diff / se;
    let df = (va + vb).powi(2) / (va * va / (na - 1.0) + vb * vb / (nb - 1.0));
    Welch { t, df, p_greater: 1.0 - t_cdf(t, df) }
}

/// "mean(a) > mean(b)" at [`ALPHA`], one-sided either way.
#[must_use]
pub fn greater(a: &[f64], b: &[f64]) -> (Outcome, Welch) {
    let w = welch(a, b);
    let outcome = if w.p_greater < ALPHA {
        Outcome::Holds
    } else if 1.0 - w.p_greater < ALPHA {
        Outcome::Fails
    } else {
        Outcome::NotDistinguishable
    };
    (outcome, w)
}

/// "mean(xs) < bound", by the 95 % interval.
#[must_use]
pub fn below(xs: &[f64], bound: f64) -> (Outcome, Interval) {
    let i = interval(xs);
    let outcome = if i.hi < bound {
        Outcome::Holds
    } else if i.lo > bound {
        Outcome::Fails
    } else {
        Outcome::NotDistinguishable
    };
    (outcome, i)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_t_distribution_matches_its_tables() {
        // Two-sided 5 % critical values: df 1 → 12.706, 10 → 2.228, 30 → 2.042; ∞ → 1.960.
        for (df, t) in [(1.0, 12.706_2), (10.0, 2.228_1), (30.0, 2.042_3), (1e7, 1.960_0)] {
            assert!((t_quantile(0.975, df) - t).abs() < 1e-3, "df {df}: {}", t_quantile(0.975, df));
        }
        // df = 1 is Cauchy: P(T ≤ t) = 1/2 + atan(t)/π.
        for t in [-3.0, -0.5, 0.0, 0.7, 4.0_f64] {
            assert!((t_cdf(t, 1.0) - (0.5 + t.atan() / std::f64::consts::PI)).abs() < 1e-12, "{t}");
        }
        // df = 2: P(T ≤ t) = 1/2 + t / (2 √(2 + t²)).
        for t in [-2.0, 0.3, 5.0_f64] {
            assert!((t_cdf(t, 2.0) - (0.5 + t / (2.0 * (2.0 + t * t).sqrt()))).abs() < 1e-12, "{t}");
        }
    }

    #[test]
    fn intervals_and_welch_on_known_samples() {
        let a = [1.0, 2.0, 3.0, 4.0, 5.0];
        let i = interval(&a);
        // mean 3, s = √2.5, t(0.975, 4) = 2.7764: half-width 1.9632.
        assert!((i.mean - 3.0).abs() < 1e-12 && (i.hi - 3.0 - 2.776_445 * (2.5f64 / 5.0).sqrt()).abs() < 1e-5, "{i:?}");
        // Welch by hand: a vs a + 3 (equal variances): t = −3/√(2·2.5/5) = −3, df = 8.
        let b: Vec<f64> = a.iter().map(|x| x + 3.0).collect();
        let w = welch(&a, &b);
        assert!((w.t + 3.0).abs() < 1e-12 && (w.df - 8.0).abs() < 1e-12, "{w:?}");
        assert!((w.p_greater - t_cdf(3.0, 8.0)).abs() < 1e-12);
        assert_eq!(greater(&b, &a).0, Outcome::Holds);
        assert_eq!(greater(&a, &b).0, Outcome::Fails);
        assert_eq!(greater(&a, &[1.5, 2.5, 3.5, 2.0, 4.0]).0, Outcome::NotDistinguishable);
        assert_eq!(below(&a, 10.0).0, Outcome::Holds);
        assert_eq!(below(&a, 3.5).0, Outcome::NotDistinguishable);
        assert_eq!(below(&a, 0.5).0, Outcome::Fails);
    }
}
