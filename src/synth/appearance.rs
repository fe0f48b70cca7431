//! Appearance variety: per-frame lighting, colour, albedo and camera response, so that a
//! model trained on `synth` frames cannot learn one renderer's look (one light level,
//! one colour cast, a linear camera) instead of the aerosol.
//!
//! Every quantity is drawn per frame from the frame's seed (independently of the scene
//! layout, so poses and masks do not depend on it) over the ranges of
//! [`AppearanceRanges`], recorded in `<dataset>/appearance_params.json`. The pipeline of a
//! frame: albedo × gain (objects and background apart) with a saturation change →
//! shading with the drawn light intensity and ambient → × the light's colour cast → the
//! aerosol (airlight lit by the same light) → × exposure (an auto-exposure that puts the
//! clean frame's mean display luminance at a drawn target; the same for both halves, as
//! with a locked exposure) → clipping at the sensor's white → the camera's gamma →
//! 8 bits with noise that grows with the gain.

use super::noise;
use super::scene::Draw;
use crate::error::FieldError;
use serde::{Deserialize, Serialize};

/// The ranges appearance is drawn from (`[lo, hi]`; log-uniform for the multiplicative
/// ones). `enabled: false` renders every frame with the fixed look of ra6d ≤ 0.1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AppearanceRanges {
    /// Draw appearance per frame (false: the fixed look).
    pub enabled: bool,
    /// Diffuse light intensity at 750 mm (fixed look: 0.5), log-uniform.
    pub light_intensity: [f64; 2],
    /// Ambient light (fixed look: 0.35), uniform.
    pub ambient: [f64; 2],
    /// Colour temperature of the residual cast after the camera's white balance:
    /// −1 cool (daylight through a window) … +1 warm (tungsten), uniform.
    pub warmth: [f64; 2],
    /// Green–magenta tint of the cast, uniform.
    pub tint: [f64; 2],
    /// Albedo gain of the objects (targets and distractors), log-uniform.
    pub object_albedo: [f64; 2],
    /// Albedo gain of the table and wall (white walls up to grey), log-uniform.
    pub background_albedo: [f64; 2],
    /// Saturation factor of every albedo (0 grey, 1 unchanged), uniform.
    pub saturation: [f64; 2],
    /// Mean display luminance the auto-exposure aims the clean frame at, uniform.
    pub exposure_target: [f64; 2],
    /// Camera gamma (display = linear^(1/γ); 1 = the fixed look, sRGB ≈ 2.2), uniform.
    pub gamma: [f64; 2],
    /// Camera gain: multiplies the sensor noise `rgb_noise`, log-uniform.
    pub gain: [f64; 2],
    /// Chroma of the table's and the wall's paint (each its own uniform hue; 0 keeps the
    /// texture's grey or tint, 1 a strong colour), uniform. Absent in ra6d ≤ 0.1
    /// datasets' files: no colour.
    #[serde(default = "no_colour")]
    pub background_chroma: [f64; 2],
}

fn no_colour() -> [f64; 2] {
    [0.0, 0.0]
}

/// What a surface is, for its albedo.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Surface {
    /// A target or distractor.
    Object,
    /// The table.
    Table,
    /// The wall.
    Wall,
}

impl Default for AppearanceRanges {
    fn default() -> Self {
        AppearanceRanges {
            enabled: true,
            light_intensity: [0.3, 1.2],
            ambient: [0.05, 0.6],
            warmth: [-1.0, 1.0],
            tint: [-1.0, 1.0],
            object_albedo: [0.75, 1.3],
            background_albedo: [0.35, 2.2],
            saturation: [0.6, 1.3],
            exposure_target: [0.3, 0.6],
            gamma: [1.0, 2.4],
            gain: [0.6, 3.0],
            background_chroma: [0.0, 0.6],
        }
    }
}

impl AppearanceRanges {
    /// Checks every range; the error names the field.
    pub fn check(&self) -> Result<(), FieldError> {
        // (name, range, the smallest allowed value, whether lo must exceed it)
        let fields = [
            ("light_intensity", self.light_intensity, 0.0, true),
            ("ambient", self.ambient, 0.0, false),
            ("warmth", self.warmth, -1.0, false),
            ("tint", self.tint, -1.0, false),
            ("object_albedo", self.object_albedo, 0.0, true),
            ("background_albedo", self.background_albedo, 0.0, true),
            ("saturation", self.saturation, 0.0, false),
            ("exposure_target", self.exposure_target, 0.0, true),
            ("gamma", self.gamma, 0.0, true),
            ("gain", self.gain, 0.0, false),
            ("background_chroma", self.background_chroma, 0.0, false),
        ];
        for (name, [lo, hi], min, strict) in fields {
            if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                return Err(FieldError::new(
                    name,
                    format!("expected [lo, hi] with lo ≤ hi, got [{lo}, {hi}]"),
                ));
            }
            if lo < min || (strict && lo == min) {
                return Err(FieldError::new(
                    name,
                    format!("range [{lo}, {hi}] out of bounds"),
                ));
            }
        }
        for (name, [_, hi]) in [("warmth", self.warmth), ("tint", self.tint)] {
            if hi > 1.0 {
                return Err(FieldError::new(name, "expected values in [−1, 1]"));
            }
        }
        if self.background_chroma[1] > 1.0 {
            return Err(FieldError::new(
                "background_chroma",
                "expected values in [0, 1]",
            ));
        }
        if self.exposure_target[1] >= 1.0 {
            return Err(FieldError::new(
                "exposure_target",
                "expected values below 1",
            ));
        }
        Ok(())
    }

    /// Draws one frame's appearance (the fixed look when disabled).
    pub fn draw(&self, seed: u64) -> Appearance {
        if !self.enabled {
            return Appearance::fixed();
        }
        let mut d = Draw::new(noise::hash(seed, &[31]));
        let lin = |d: &mut Draw, r: [f64; 2]| d.uniform(r[0], r[1]);
        let log = |d: &mut Draw, r: [f64; 2]| d.uniform(r[0].ln(), r[1].ln()).exp();
        let warmth = lin(&mut d, self.warmth);
        let tint = lin(&mut d, self.tint);
        Appearance {
            light_intensity: log(&mut d, self.light_intensity),
            ambient: lin(&mut d, self.ambient),
            cast: [
                1.0 + 0.14 * warmth - 0.02 * tint,
                1.0 + 0.05 * tint,
                1.0 - 0.18 * warmth - 0.02 * tint,
            ],
            object_albedo: log(&mut d, self.object_albedo),
            background_albedo: log(&mut d, self.background_albedo),
            saturation: lin(&mut d, self.saturation),
            exposure_target: Some(lin(&mut d, self.exposure_target)),
            gamma: lin(&mut d, self.gamma),
            gain: log(&mut d, self.gain),
            table_colour: paint(&mut d, self.background_chroma),
            wall_colour: paint(&mut d, self.background_chroma),
        }
    }
}

/// A paint colour of unit luminance: chroma `c` drawn from `range` towards a uniform hue
/// (components max(0.02, 1 + 2c·cos(h − k·2π/3)), then divided by their luminance: from
/// c = 0.5 on, the colour's weakest channel is almost black, as in saturated paint).
fn paint(d: &mut Draw, range: [f64; 2]) -> [f64; 3] {
    let c = d.uniform(range[0], range[1]);
    let h = d.uniform(0.0, std::f64::consts::TAU);
    let third = std::f64::consts::TAU / 3.0;
    let v = [0.0, 1.0, 2.0].map(|k| (1.0 + 2.0 * c * (h - k * third).cos()).max(0.02));
    let y = 0.299 * v[0] + 0.587 * v[1] + 0.114 * v[2];
    v.map(|x| x / y)
}

/// One frame's appearance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Appearance {
    /// Diffuse light intensity.
    pub light_intensity: f64,
    /// Ambient light.
    pub ambient: f64,
    /// Colour multiplier of the light (and of the airlight it lights).
    pub cast: [f64; 3],
    /// Albedo gain of objects.
    pub object_albedo: f64,
    /// Albedo gain of table and wall.
    pub background_albedo: f64,
    /// Saturation factor.
    pub saturation: f64,
    /// Auto-exposure target (`None`: exposure 1).
    pub exposure_target: Option<f64>,
    /// Camera gamma.
    pub gamma: f64,
    /// Camera gain (noise multiplier).
    pub gain: f64,
    /// Colour multiplier of the table's albedo (unit luminance).
    pub table_colour: [f64; 3],
    /// Colour multiplier of the wall's albedo (unit luminance).
    pub wall_colour: [f64; 3],
}

impl Appearance {
    /// The fixed look (ra6d ≤ 0.1): default light, no cast, linear camera.
    pub fn fixed() -> Self {
        Appearance {
            light_intensity: 0.5,
            ambient: 0.35,
            cast: [1.0; 3],
            object_albedo: 1.0,
            background_albedo: 1.0,
            saturation: 1.0,
            exposure_target: None,
            gamma: 1.0,
            gain: 1.0,
            table_colour: [1.0; 3],
            wall_colour: [1.0; 3],
        }
    }

    /// Whether this is the fixed look (every step an identity).
    pub fn is_fixed(&self) -> bool {
        *self == Self::fixed()
    }

    /// An albedo after the surface's paint colour, gain and saturation.
    pub fn albedo(&self, a: [f32; 3], surface: Surface) -> [f32; 3] {
        let (g, paint) = match surface {
            Surface::Object => (self.object_albedo, [1.0; 3]),
            Surface::Table => (self.background_albedo, self.table_colour),
            Surface::Wall => (self.background_albedo, self.wall_colour),
        };
        let a = [0, 1, 2].map(|c| f64::from(a[c]) * paint[c]);
        let y = 0.299 * a[0] + 0.587 * a[1] + 0.114 * a[2];
        a.map(|c| ((y + (c - y) * self.saturation) * g).clamp(0.0, 0.95) as f32)
    }

    /// The radiance a white surface facing the light gets at the reference distance,
    /// relative to the fixed look's (scales the airlight: the steam is lit by the same
    /// light).
    pub fn illumination(&self) -> f64 {
        (self.ambient + self.light_intensity) / (0.35 + 0.5)
    }

    /// The exposure putting the clean frame's mean display luminance at the target,
    /// from the mean linear luminance (clamped to [0.2, 10]).
    pub fn exposure(&self, mean_linear_luminance: f64) -> f64 {
        match self.exposure_target {
            None => 1.0,
            Some(t) => (t.powf(self.gamma) / mean_linear_luminance.max(1e-6)).clamp(0.2, 10.0),
        }
    }

    /// The camera's response to an exposed linear value: clip at white, then gamma.
    pub fn respond(&self, x: f32) -> f32 {
        let x = x.clamp(0.0, 1.0);
        if self.gamma == 1.0 {
            x
        } else {
            x.powf((1.0 / self.gamma) as f32)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_stay_in_their_ranges_and_are_deterministic() {
        let r = AppearanceRanges::default();
        r.check().unwrap();
        for s in 0..200 {
            let a = r.draw(s);
            assert_eq!(a, r.draw(s));
            assert!((r.gamma[0]..=r.gamma[1]).contains(&a.gamma));
            assert!(
                (r.light_intensity[0]..=r.light_intensity[1] + 1e-12).contains(&a.light_intensity)
            );
            assert!(a.cast.iter().all(|c| (0.8..1.2).contains(c)));
            for p in [a.table_colour, a.wall_colour] {
                let y = 0.299 * p[0] + 0.587 * p[1] + 0.114 * p[2];
                assert!((y - 1.0).abs() < 1e-12 && p.iter().all(|c| *c >= 0.0));
            }
        }
        let off = AppearanceRanges {
            enabled: false,
            ..r.clone()
        };
        assert!(off.draw(3).is_fixed());
        let bad = AppearanceRanges {
            gamma: [2.0, 1.0],
            ..r
        };
        assert_eq!(bad.check().unwrap_err().field, "gamma");
    }

    #[test]
    fn exposure_hits_the_target_and_gamma_is_applied() {
        let a = Appearance {
            exposure_target: Some(0.5),
            gamma: 2.0,
            ..Appearance::fixed()
        };
        // mean linear 0.1: e = 0.25 / 0.1 = 2.5, and (2.5·0.1)^(1/2) = 0.5
        let e = a.exposure(0.1);
        assert!((e - 2.5).abs() < 1e-12);
        assert!((f64::from(a.respond((0.1 * e) as f32)) - 0.5).abs() < 1e-6);
        assert_eq!(a.respond(3.0), 1.0);
        // saturation 0 makes grey at the luminance
        let g = Appearance {
            saturation: 0.0,
            ..Appearance::fixed()
        }
        .albedo([0.8, 0.2, 0.1], Surface::Object);
        assert!((g[0] - g[1]).abs() < 1e-6 && (g[1] - g[2]).abs() < 1e-6);
    }
}
