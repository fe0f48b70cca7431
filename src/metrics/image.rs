//! Image restoration quality: PSNR on RGB and SSIM on luminance (Wang et al. 2004: 11×11
//! Gaussian window, σ = 1.5, K1 = 0.01, K2 = 0.03, L = 255).

use crate::image::RgbImage;

/// PSNR (dB) of `a` against the reference `b` over all RGB values; infinite when equal.
pub fn psnr(a: &RgbImage, b: &RgbImage) -> f64 {
    let mse = a
        .data()
        .iter()
        .zip(b.data())
        .map(|(x, y)| (f64::from(*x) - f64::from(*y)).powi(2))
        .sum::<f64>()
        / a.data().len().max(1) as f64;
    if mse == 0.0 {
        f64::INFINITY
    } else {
        10.0 * (255.0 * 255.0 / mse).log10()
    }
}

fn gaussian_blur(src: &[f64], w: usize, h: usize) -> Vec<f64> {
    const R: isize = 5;
    let k: Vec<f64> = (-R..=R)
        .map(|i| (-(i * i) as f64 / (2.0 * 1.5 * 1.5)).exp())
        .collect();
    let s: f64 = k.iter().sum();
    let k: Vec<f64> = k.iter().map(|v| v / s).collect();
    let pass = |src: &[f64], horizontal: bool| -> Vec<f64> {
        let mut out = vec![0.0; w * h];
        for v in 0..h {
            for u in 0..w {
                let (mut acc, mut wsum) = (0.0, 0.0);
                for (j, kv) in k.iter().enumerate() {
                    let o = j as isize - R;
                    let (uu, vv) = if horizontal {
                        (u as isize + o, v as isize)
                    } else {
                        (u as isize, v as isize + o)
                    };
                    if uu < 0 || vv < 0 || uu >= w as isize || vv >= h as isize {
                        continue;
                    }
                    acc += kv * src[vv as usize * w + uu as usize];
                    wsum += kv;
                }
                out[v * w + u] = acc / wsum;
            }
        }
        out
    };
    pass(&pass(src, true), false)
}

/// Mean SSIM of the luminance of `a` against `b`.
pub fn ssim(a: &RgbImage, b: &RgbImage) -> f64 {
    let (w, h) = (a.width(), a.height());
    let y = |img: &RgbImage| -> Vec<f64> {
        img.data()
            .chunks_exact(3)
            .map(|p| 0.299 * f64::from(p[0]) + 0.587 * f64::from(p[1]) + 0.114 * f64::from(p[2]))
            .collect()
    };
    let (x, z) = (y(a), y(b));
    let (c1, c2) = ((0.01f64 * 255.0).powi(2), (0.03f64 * 255.0).powi(2));
    let mx = gaussian_blur(&x, w, h);
    let mz = gaussian_blur(&z, w, h);
    let xx: Vec<f64> = x.iter().map(|v| v * v).collect();
    let zz: Vec<f64> = z.iter().map(|v| v * v).collect();
    let xz: Vec<f64> = x.iter().zip(&z).map(|(p, q)| p * q).collect();
    let (sxx, szz, sxz) = (
        gaussian_blur(&xx, w, h),
        gaussian_blur(&zz, w, h),
        gaussian_blur(&xz, w, h),
    );
    let mut total = 0.0;
    for i in 0..w * h {
        let (vx, vz, cxz) = (
            sxx[i] - mx[i] * mx[i],
            szz[i] - mz[i] * mz[i],
            sxz[i] - mx[i] * mz[i],
        );
        total += ((2.0 * mx[i] * mz[i] + c1) * (2.0 * cxz + c2))
            / ((mx[i] * mx[i] + mz[i] * mz[i] + c1) * (vx + vz + c2));
    }
    total / (w * h).max(1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::ImageSize;

    #[test]
    fn psnr_and_ssim_by_hand() {
        let s = ImageSize::new(32, 24);
        let a =
            RgbImage::from_vec(s, (0..32 * 24 * 3).map(|i| (i * 7 % 251) as u8).collect()).unwrap();
        assert_eq!(psnr(&a, &a), f64::INFINITY);
        assert!((ssim(&a, &a) - 1.0).abs() < 1e-12);
        // every value off by 5: MSE 25 → PSNR = 10·log10(255²/25) = 10·log10(2601) dB
        let b = RgbImage::from_vec(
            s,
            a.data()
                .iter()
                .map(|v| v.saturating_add(5).clamp(5, 250))
                .collect(),
        )
        .unwrap();
        let c = RgbImage::from_vec(
            s,
            (0..32 * 24 * 3)
                .map(|i| if i % 2 == 0 { 100 } else { 110 })
                .collect(),
        )
        .unwrap();
        let d = RgbImage::from_vec(
            s,
            (0..32 * 24 * 3)
                .map(|i| if i % 2 == 0 { 105 } else { 115 })
                .collect(),
        )
        .unwrap();
        assert!(
            (psnr(&c, &d) - 34.151_403_52).abs() < 1e-6,
            "{}",
            psnr(&c, &d)
        );
        assert!(ssim(&a, &b) < 1.0);
        // a constant image against a textured one is far from similar
        assert!(ssim(&RgbImage::filled(s, 128), &a) < 0.2);
    }
}
