//! Rank statistics: average ranks with ties, Pearson and Spearman correlation, the
//! fast attention/error Spearman with its frame bootstrap ([`rank`]), and the binned
//! coefficient of the paper's Fig. 2.

pub mod rank;

/// 1-based ranks of `values`, ties sharing the average of the ranks they span (the
/// convention of `scipy.stats.rankdata(method="average")`). NaNs rank last.
pub fn average_ranks(values: &[f64]) -> Vec<f64> {
    let mut idx: Vec<usize> = (0..values.len()).collect();
    idx.sort_by(|&a, &b| values[a].total_cmp(&values[b]));
    let mut ranks = vec![0.0; values.len()];
    let mut i = 0;
    while i < idx.len() {
        let mut j = i + 1;
        while j < idx.len() && values[idx[j]] == values[idx[i]] {
            j += 1;
        }
        // positions i..j hold ranks i+1..=j: their average
        let r = (i + 1 + j) as f64 / 2.0;
        for &k in &idx[i..j] {
            ranks[k] = r;
        }
        i = j;
    }
    ranks
}

/// Pearson correlation of two equally long samples; `None` when shorter than 2 or
/// when either has no variance.
pub fn pearson(a: &[f64], b: &[f64]) -> Option<f64> {
    let n = a.len();
    if n < 2 || b.len() != n {
        return None;
    }
    let ma = a.iter().sum::<f64>() / n as f64;
    let mb = b.iter().sum::<f64>() / n as f64;
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        let (dx, dy) = (x - ma, y - mb);
        sab += dx * dy;
        saa += dx * dx;
        sbb += dy * dy;
    }
    if saa == 0.0 || sbb == 0.0 {
        return None;
    }
    Some(sab / (saa * sbb).sqrt())
}

/// Spearman's ρ: Pearson correlation of the average ranks.
pub fn spearman(a: &[f64], b: &[f64]) -> Option<f64> {
    pearson(&average_ranks(a), &average_ranks(b))
}

/// One attention level of the binned coefficient.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Bin {
    /// Lowest attention rounded to this level.
    pub lo: f64,
    /// Highest attention rounded to this level.
    pub hi: f64,
    /// Pixels at this level.
    pub pixels: u64,
    /// Their mean attention.
    pub mean_attention: f64,
    /// Their mean depth error (mm).
    pub mean_error_mm: f64,
}

/// Accumulates the binned statistic: attention rounded to the nearest of 0, 1/(B−1), …, 1
/// (bin k = ⌊a·(B−1) + ½⌋).
#[derive(Debug, Clone, PartialEq)]
pub struct Binner {
    sums: Vec<(u64, f64, f64)>,
}

impl Binner {
    /// `bins` levels (at least 2).
    pub fn new(bins: usize) -> Self {
        Binner {
            sums: vec![(0, 0.0, 0.0); bins.max(2)],
        }
    }

    /// The level of attention `a`.
    pub fn level(&self, a: f64) -> usize {
        let b = self.sums.len();
        ((a.clamp(0.0, 1.0) * (b - 1) as f64 + 0.5).floor() as usize).min(b - 1)
    }

    /// Adds a pixel.
    pub fn add(&mut self, attention: f64, error_mm: f64) {
        let k = self.level(attention);
        let s = &mut self.sums[k];
        s.0 += 1;
        s.1 += attention;
        s.2 += error_mm;
    }

    /// The raw sums per level: pixels, Σ attention, Σ error (for partial results).
    pub fn raw(&self) -> &[(u64, f64, f64)] {
        &self.sums
    }

    /// A binner from [`Binner::raw`] sums.
    pub fn from_raw(sums: Vec<(u64, f64, f64)>) -> Self {
        Binner { sums }
    }

    /// Merges another binner with the same number of levels.
    pub fn merge(&mut self, o: &Binner) {
        for (a, b) in self.sums.iter_mut().zip(&o.sums) {
            a.0 += b.0;
            a.1 += b.1;
            a.2 += b.2;
        }
    }

    /// The levels (empty ones included, with zero pixels).
    pub fn bins(&self) -> Vec<Bin> {
        let b = (self.sums.len() - 1) as f64;
        self.sums
            .iter()
            .enumerate()
            .map(|(k, &(n, sa, se))| Bin {
                lo: ((k as f64 - 0.5) / b).max(0.0),
                hi: ((k as f64 + 0.5) / b).min(1.0),
                pixels: n,
                mean_attention: if n > 0 { sa / n as f64 } else { 0.0 },
                mean_error_mm: if n > 0 { se / n as f64 } else { 0.0 },
            })
            .collect()
    }

    /// Spearman ρ between the level and its mean error over the non-empty levels (the
    /// statistic that reproduces the paper's Fig. 2 coefficients).
    pub fn spearman(&self) -> Option<f64> {
        let (lv, er): (Vec<f64>, Vec<f64>) = self
            .bins()
            .iter()
            .enumerate()
            .filter(|(_, b)| b.pixels > 0)
            .map(|(k, b)| (k as f64, b.mean_error_mm))
            .unzip();
        spearman(&lv, &er)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_scipy_golden_values_with_ties() {
        // tests/data/make_spearman_golden.py (scipy.stats.spearmanr)
        let g: serde_json::Value =
            serde_json::from_str(include_str!("../../tests/data/spearman_golden.json")).unwrap();
        for case in g["cases"].as_array().unwrap() {
            let a: Vec<f64> = case["attention"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            let e: Vec<f64> = case["error"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            let want = case["spearman"].as_f64().unwrap();
            let got = spearman(&a, &e).unwrap();
            assert!(
                (got - want).abs() < 1e-12,
                "sort-based {got} vs scipy {want}"
            );
            // Spearman is Pearson on average ranks
            let p = pearson(&average_ranks(&a), &average_ranks(&e)).unwrap();
            assert_eq!(p, got);
            let samples: Vec<u64> = a
                .iter()
                .zip(&e)
                .map(|(x, y)| {
                    rank::pack(&rank::Sample {
                        attention: *x as f32,
                        error: *y as u16,
                        frame: 0,
                    })
                })
                .collect();
            let fast = rank::spearman_samples(samples, 1).0.unwrap();
            assert!(
                (fast - want).abs() < 1e-12,
                "counting/radix {fast} vs scipy {want}"
            );
        }
    }

    #[test]
    fn binned_coefficient_on_a_constructed_case() {
        // 11 levels; level k holds pixels at attention k/10 with mean error e_k. Errors
        // rise except levels 3 and 4 swapped and level 7 empty: 10 non-empty levels, one
        // swapped pair: Σd² = 2 → ρ = 1 − 6·2/(10·99) = 0.98787…
        let mut b = Binner::new(11);
        let e = [1.0, 2.0, 3.0, 5.0, 4.0, 6.0, 7.0, 0.0, 9.0, 10.0, 11.0];
        for (k, ek) in e.iter().enumerate() {
            if k == 7 {
                continue;
            }
            // two pixels a hair off the level centre: both round to level k
            let a = k as f64 / 10.0;
            b.add((a - 0.04).max(0.0), ek - 0.5);
            b.add((a + 0.04).min(1.0), ek + 0.5);
        }
        let rho = b.spearman().unwrap();
        assert!((rho - (1.0 - 12.0 / 990.0)).abs() < 1e-12, "{rho}");
        let bins = b.bins();
        assert_eq!(bins[7].pixels, 0);
        assert_eq!(bins[3].mean_error_mm, 5.0);
        assert_eq!((bins[0].lo, bins[0].hi), (0.0, 0.05));
        assert_eq!(b.level(0.05), 1); // ⌊0.05·10 + ½⌋ = 1
                                      // the paper's whole-scene 0.9091 is ρ on 11 untied levels with Σd² = 20
        assert!((1.0 - 6.0 * 20.0 / (11.0 * 120.0) - 0.9091f64).abs() < 1e-4);
    }

    #[test]
    fn ranks_with_ties_by_hand() {
        assert_eq!(
            average_ranks(&[10.0, 20.0, 10.0, 30.0, 20.0, 20.0]),
            vec![1.5, 4.0, 1.5, 6.0, 4.0, 4.0]
        );
    }

    #[test]
    fn spearman_by_hand() {
        // untied: ρ = 1 − 6Σd²/(n(n²−1)); ranks a = 1..5, b = 2,1,4,3,5: Σd² = 4 → 0.8
        let a = [1.0, 2.0, 3.0, 4.0, 5.0];
        let b = [20.0, 10.0, 40.0, 30.0, 50.0];
        assert!((spearman(&a, &b).unwrap() - 0.8).abs() < 1e-12);
        assert!((spearman(&a, &a.map(|x: f64| x.exp())).unwrap() - 1.0).abs() < 1e-12);
        assert_eq!(spearman(&[1.0, 1.0], &[2.0, 3.0]), None);
    }
}
