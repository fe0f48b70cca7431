//! The Attention-Guided Point cloud (AGP) and its clean twin (DESIGN.md §5, §8).
//!
//! Valid depth is back-projected with `cam_K` and `depth_scale` (metres, camera frame);
//! normals are computed as FFB6D's normalSpeed does (image-space least squares on the
//! depth); colour is the restored (or raw) RGB, attention the map at the pixel. Points are
//! a seeded random choice without replacement among the valid pixels (all of them when
//! fewer), in the random order of the draw, like FFB6D's shuffled `choose`. When the clean
//! half is given, only pixels valid in both depths are candidates, and the clean cloud
//! uses exactly the same pixels, so that points correspond one to one.

use crate::camera::Intrinsics;
use crate::image::{DepthMap, FloatMap, RgbImage};
use crate::io::ply::{Element, Ply, PlyFormat, ScalarType};
use rand::SeedableRng;

/// Version written in the PLY header.
pub const FORMAT_VERSION: u32 = 1;
/// Depths beyond this (mm) get no normal (normalSpeed's limit).
pub const NORMAL_MAX_DEPTH_MM: f64 = 2000.0;
/// Neighbour offset of the normal estimate (px).
pub const NORMAL_STEP: usize = 5;
/// Largest depth jump (mm) to a neighbour that still counts.
pub const NORMAL_MAX_JUMP_MM: f64 = 20.0;

/// One point of a cloud.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CloudPoint {
    /// Position (m, camera frame).
    pub xyz: [f32; 3],
    /// Colour.
    pub rgb: [u8; 3],
    /// Unit normal (camera frame, towards the camera), or zero where none was estimated.
    pub normal: [f32; 3],
    /// Attention in [0, 1] (AGP only).
    pub attention: Option<f32>,
    /// Pixel column.
    pub u: u16,
    /// Pixel row.
    pub v: u16,
}

/// A point cloud with the comments of its PLY header.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Cloud {
    /// Points.
    pub points: Vec<CloudPoint>,
}

/// Per-pixel normals of a depth map (normalSpeed's method): for pixels nearer than
/// [`NORMAL_MAX_DEPTH_MM`], the 8 neighbours at ±[`NORMAL_STEP`] px whose depth differs by
/// less than [`NORMAL_MAX_JUMP_MM`] give a least-squares depth gradient (z_u, z_v); the
/// normal of the back-projected surface is then
/// n ∝ (fx·z_u, fy·z_v, −(z + (u − cx)·z_u + (v − cy)·z_v)), facing the camera; a 3×3
/// median per channel follows, renormalised to unit length, and a 5 px border is zero.
pub fn normals(depth: &DepthMap, k: &Intrinsics) -> Vec<[f32; 3]> {
    let all: Vec<usize> = (0..depth.size().area()).collect();
    normals_at(depth, k, &all)
}

/// The raw (unfiltered) normal at pixel (u, v), zero where none can be estimated.
fn raw_normal(depth: &DepthMap, k: &Intrinsics, u: usize, v: usize) -> [f32; 3] {
    let (w, h) = (depth.size().width, depth.size().height);
    if u < NORMAL_STEP || v < NORMAL_STEP || u + NORMAL_STEP >= w || v + NORMAL_STEP >= h {
        return [0.0; 3];
    }
    let Some(d) = depth.mm(u, v) else {
        return [0.0; 3];
    };
    if d >= NORMAL_MAX_DEPTH_MM {
        return [0.0; 3];
    }
    let s = NORMAL_STEP as isize;
    let offs: [(isize, isize); 8] = [
        (-s, 0),
        (s, 0),
        (0, -s),
        (0, s),
        (-s, -s),
        (s, s),
        (-s, s),
        (s, -s),
    ];
    let (mut suu, mut suv, mut svv, mut sud, mut svd) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for (du, dv) in offs {
        let (uu, vv) = ((u as isize + du) as usize, (v as isize + dv) as usize);
        let Some(dn) = depth.mm(uu, vv) else { continue };
        let dd = dn - d;
        if dd.abs() >= NORMAL_MAX_JUMP_MM {
            continue;
        }
        let (fu, fv) = (du as f64, dv as f64);
        suu += fu * fu;
        suv += fu * fv;
        svv += fv * fv;
        sud += fu * dd;
        svd += fv * dd;
    }
    let det = suu * svv - suv * suv;
    if det.abs() < 1e-9 {
        return [0.0; 3];
    }
    let zu = (svv * sud - suv * svd) / det;
    let zv = (suu * svd - suv * sud) / det;
    let n = [
        k.fx * zu,
        k.fy * zv,
        -(d + (u as f64 - k.cx) * zu + (v as f64 - k.cy) * zv),
    ];
    let norm = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
    if norm > 0.0 {
        n.map(|c| (c / norm) as f32)
    } else {
        [0.0; 3]
    }
}

/// [`normals`] at the given flat pixel indices only (the raw normals of their 3×3
/// neighbourhoods are computed once each), in the order given.
pub fn normals_at(depth: &DepthMap, k: &Intrinsics, pixels: &[usize]) -> Vec<[f32; 3]> {
    let (w, h) = (depth.size().width, depth.size().height);
    let mut cache: Vec<[f32; 3]> = vec![[0.0; 3]; w * h];
    let mut known: Vec<bool> = vec![false; w * h];
    let mut raw = |u: usize, v: usize| -> [f32; 3] {
        let i = v * w + u;
        if !known[i] {
            cache[i] = raw_normal(depth, k, u, v);
            known[i] = true;
        }
        cache[i]
    };
    pixels
        .iter()
        .map(|&i| {
            let (u, v) = (i % w, i / w);
            if u < NORMAL_STEP || v < NORMAL_STEP || u + NORMAL_STEP >= w || v + NORMAL_STEP >= h {
                return [0.0; 3];
            }
            if raw(u, v) == [0.0; 3] {
                return [0.0; 3];
            }
            // 3×3 median per channel
            let mut win = [[0.0f32; 3]; 9];
            let mut j = 0;
            for dv in 0..3 {
                for du in 0..3 {
                    win[j] = raw(u + du - 1, v + dv - 1);
                    j += 1;
                }
            }
            let m = [0, 1, 2].map(|c| {
                let mut ch = win.map(|n| n[c]);
                ch.sort_by(f32::total_cmp);
                ch[4]
            });
            // the per-channel median is not unit length: renormalise (zero if it
            // cancels out)
            let norm = (m[0] * m[0] + m[1] * m[1] + m[2] * m[2]).sqrt();
            if norm > 1e-6 {
                m.map(|c| c / norm)
            } else {
                [0.0; 3]
            }
        })
        .collect()
}

/// Inputs of [`build`] for one condition.
#[derive(Debug, Clone, Copy)]
pub struct View<'a> {
    /// Depth.
    pub depth: &'a DepthMap,
    /// Colour (restored or raw for the AGP, clean for the clean cloud).
    pub rgb: &'a RgbImage,
}

/// Builds the AGP (and, when `clean` is given, the clean cloud on the same pixels).
/// Sizes must agree (checked by the caller). `points` > 0.
pub fn build(
    aerosol: View<'_>,
    attention: &FloatMap,
    clean: Option<View<'_>>,
    k: &Intrinsics,
    points: usize,
    seed: u64,
) -> (Cloud, Option<Cloud>) {
    let size = aerosol.depth.size();
    let w = size.width;
    let valid: Vec<usize> = (0..size.area())
        .filter(|&i| {
            aerosol.depth.raw.data()[i] > 0 && clean.is_none_or(|c| c.depth.raw.data()[i] > 0)
        })
        .collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let chosen: Vec<usize> = if valid.len() <= points {
        let mut all = valid.clone();
        rand::seq::SliceRandom::shuffle(all.as_mut_slice(), &mut rng);
        all
    } else {
        rand::seq::index::sample(&mut rng, valid.len(), points)
            .into_iter()
            .map(|j| valid[j])
            .collect()
    };
    let cloud = |view: View<'_>, att: Option<&FloatMap>| -> Cloud {
        let nrm = normals_at(view.depth, k, &chosen);
        Cloud {
            points: chosen
                .iter()
                .zip(&nrm)
                .map(|(&i, &normal)| {
                    let (u, v) = (i % w, i / w);
                    let z = f64::from(view.depth.raw.data()[i]) * view.depth.depth_scale / 1000.0;
                    let p = k.back_project(u as f64, v as f64, z);
                    let c = view.rgb.pixel(u, v);
                    CloudPoint {
                        xyz: [p.x as f32, p.y as f32, p.z as f32],
                        rgb: [c[0], c[1], c[2]],
                        normal,
                        attention: att.map(|a| a.data()[i]),
                        u: u as u16,
                        v: v as u16,
                    }
                })
                .collect(),
        }
    };
    let agp = cloud(aerosol, Some(attention));
    let clean_cloud = clean.map(|c| cloud(c, None));
    (agp, clean_cloud)
}

/// The cloud as a binary little-endian PLY: `float x y z`, `uchar red green blue`,
/// `float nx ny nz`, `float attention` (AGP only), `ushort u v`, with header comments.
pub fn to_ply(cloud: &Cloud, comments: Vec<String>) -> Ply {
    let n = cloud.points.len();
    let mut e = Element::new("vertex", n);
    let col = |f: &dyn Fn(&CloudPoint) -> f64| cloud.points.iter().map(f).collect::<Vec<f64>>();
    e.add_scalar("x", ScalarType::F32, col(&|p| f64::from(p.xyz[0])));
    e.add_scalar("y", ScalarType::F32, col(&|p| f64::from(p.xyz[1])));
    e.add_scalar("z", ScalarType::F32, col(&|p| f64::from(p.xyz[2])));
    e.add_scalar("red", ScalarType::U8, col(&|p| f64::from(p.rgb[0])));
    e.add_scalar("green", ScalarType::U8, col(&|p| f64::from(p.rgb[1])));
    e.add_scalar("blue", ScalarType::U8, col(&|p| f64::from(p.rgb[2])));
    e.add_scalar("nx", ScalarType::F32, col(&|p| f64::from(p.normal[0])));
    e.add_scalar("ny", ScalarType::F32, col(&|p| f64::from(p.normal[1])));
    e.add_scalar("nz", ScalarType::F32, col(&|p| f64::from(p.normal[2])));
    if cloud.points.first().is_some_and(|p| p.attention.is_some()) {
        e.add_scalar(
            "attention",
            ScalarType::F32,
            col(&|p| f64::from(p.attention.unwrap_or(0.0))),
        );
    }
    e.add_scalar("u", ScalarType::U16, col(&|p| f64::from(p.u)));
    e.add_scalar("v", ScalarType::U16, col(&|p| f64::from(p.v)));
    let mut ply = Ply::new(PlyFormat::BinaryLittleEndian);
    ply.comments = comments;
    ply.elements.push(e);
    ply
}

/// Reads a cloud written by [`to_ply`] (attention optional).
pub fn from_ply(ply: &Ply, path: &std::path::Path) -> crate::Result<Cloud> {
    let v = ply
        .element("vertex")
        .ok_or_else(|| crate::Error::invalid(path, "element vertex", "missing"))?;
    let get = |n: &str| {
        v.scalar(n).ok_or_else(|| {
            crate::Error::invalid(path, format!("element vertex, property {n}"), "missing")
        })
    };
    let (x, y, z) = (get("x")?, get("y")?, get("z")?);
    let (r, g, b) = (get("red")?, get("green")?, get("blue")?);
    let (nx, ny, nz) = (get("nx")?, get("ny")?, get("nz")?);
    let (u, vv) = (get("u")?, get("v")?);
    let att = v.scalar("attention");
    Ok(Cloud {
        points: (0..v.count)
            .map(|i| CloudPoint {
                xyz: [x[i] as f32, y[i] as f32, z[i] as f32],
                rgb: [r[i] as u8, g[i] as u8, b[i] as u8],
                normal: [nx[i] as f32, ny[i] as f32, nz[i] as f32],
                attention: att.map(|a| a[i] as f32),
                u: u[i] as u16,
                v: vv[i] as u16,
            })
            .collect(),
    })
}

/// Colour source of the AGP.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RgbSource {
    /// `aerosol/restored/` (from `ra6d dehaze`).
    Restored,
    /// The raw aerosol RGB (the no-dehaze ablation).
    Raw,
}

/// Options of [`agp_dataset`].
#[derive(Debug, Clone)]
pub struct AgpConfig {
    /// Split.
    pub split: String,
    /// Objects (ids) whose frames to process; empty: all.
    pub objects: Vec<u32>,
    /// Points per cloud.
    pub points: usize,
    /// Seed (each frame's draw is seeded from it and the frame's ids).
    pub seed: u64,
    /// Colour source.
    pub rgb: RgbSource,
    /// Redo frames whose outputs exist.
    pub force: bool,
    /// The part of the frames to process.
    pub shard: crate::batch::Shard,
}

fn check_size(
    path: &std::path::Path,
    got: crate::image::ImageSize,
    want: crate::image::ImageSize,
) -> crate::Result<()> {
    if got == want {
        Ok(())
    } else {
        Err(crate::Error::invalid(
            path,
            "size",
            format!("{got} differs from the aerosol depth ({want})"),
        ))
    }
}

fn agp_frame(
    scene: &crate::dataset::Scene,
    im: u32,
    cam: &crate::dataset::bop::CameraEntry,
    cfg: &AgpConfig,
) -> crate::Result<()> {
    use crate::dataset::Condition;
    use crate::io::{exr, png};
    let k = cam.intrinsics_of(&scene.camera_path(), im)?;
    let dpath = scene.depth_path(Condition::Aerosol, im);
    let depth = png::read_depth(&dpath, cam.depth_scale)?;
    let size = depth.size();
    let rgb_path = match cfg.rgb {
        RgbSource::Restored => scene.restored_path(im),
        RgbSource::Raw => scene.rgb_path(Condition::Aerosol, im),
    };
    if !rgb_path.exists() && cfg.rgb == RgbSource::Restored {
        return Err(crate::Error::invalid(
            &rgb_path,
            "restored RGB",
            "missing: run `ra6d dehaze` first (or pass --rgb raw)",
        ));
    }
    let rgb = png::read_rgb(&rgb_path)?;
    check_size(&rgb_path, rgb.size(), size)?;
    let apath = scene.attention_path(im);
    if !apath.exists() {
        return Err(crate::Error::invalid(
            &apath,
            "attention",
            "missing: run `ra6d dehaze` first",
        ));
    }
    let att = exr::read_float_map(&apath)?;
    check_size(&apath, att.size(), size)?;
    let cd_path = scene.depth_path(Condition::Clean, im);
    let clean = if cd_path.exists() {
        let cd = png::read_depth(&cd_path, cam.depth_scale)?;
        check_size(&cd_path, cd.size(), size)?;
        let cr_path = scene.rgb_path(Condition::Clean, im);
        let cr = png::read_rgb(&cr_path)?;
        check_size(&cr_path, cr.size(), size)?;
        Some((cd, cr))
    } else {
        None
    };
    let seed = crate::synth::noise::hash(cfg.seed, &[u64::from(scene.id), u64::from(im)]);
    let (cloud, clean_cloud) = build(
        View {
            depth: &depth,
            rgb: &rgb,
        },
        &att,
        clean.as_ref().map(|(d, r)| View { depth: d, rgb: r }),
        &k,
        cfg.points,
        seed,
    );
    let kk = k.to_cam_k().map(|v| format!("{v}")).join(" ");
    let head = |kind: &str, srcs: &[&std::path::Path]| {
        let mut c = vec![
            format!("ra6d {kind} format {FORMAT_VERSION}"),
            "units m, camera frame".to_string(),
        ];
        for s in srcs {
            c.push(format!("source {}", s.display()));
        }
        c.push(format!("cam_K {kk}"));
        c.push(format!("depth_scale {}", cam.depth_scale));
        c
    };
    let write = |path: &std::path::Path, ply: &Ply| {
        crate::io::write_atomic(path, |w| {
            crate::io::ply::write_ply(ply, w).map_err(|e| crate::Error::io(path, e))
        })
    };
    if let Some(cc) = &clean_cloud {
        let cpath = scene.clean_cloud_path(im);
        write(
            &cpath,
            &to_ply(
                cc,
                head(
                    "clean cloud",
                    &[&cd_path, &scene.rgb_path(Condition::Clean, im)],
                ),
            ),
        )?;
    }
    write(
        &scene.agp_path(im),
        &to_ply(&cloud, head("agp", &[&dpath, &rgb_path, &apath])),
    )
}

/// Writes `agp/*.ply` (and `clean/cloud/*.ply` where the clean half exists) for every
/// selected frame of the split, in parallel; bad frames are reported, the rest go on.
pub fn agp_dataset(
    ds: &crate::dataset::Dataset,
    cfg: &AgpConfig,
    progress: &dyn crate::progress::Progress,
) -> crate::Result<crate::batch::BatchReport> {
    if cfg.points == 0 {
        return Err(crate::Error::setting("points", "expected at least 1"));
    }
    let frames = ds.frames(&cfg.split, &cfg.objects)?;
    // each scene's AGPs record the makers of the restored images and attention maps
    // they were built from
    use crate::dataset::provenance::{self, Derived, Provenance};
    for scene in provenance::scenes_of(&frames, |i| cfg.shard.keeps(i)) {
        let mut p = Provenance::new(
            "ra6d agp",
            match cfg.rgb {
                RgbSource::Restored => "restored",
                RgbSource::Raw => "raw",
            },
            serde_json::json!({"points": cfg.points, "seed": cfg.seed}),
        );
        let mut inputs = vec![Derived::Attention];
        if cfg.rgb == RgbSource::Restored {
            inputs.push(Derived::Restored);
        }
        for d in inputs {
            if let Some(r) = provenance::read(scene, d)? {
                p.inputs.insert(d.name().to_string(), r);
            }
        }
        provenance::claim(scene, Derived::Agp, &p, cfg.force)?;
    }
    Ok(crate::batch::run_batch(
        &frames,
        cfg.shard,
        "frames",
        progress,
        |f| {
            if f.scene.agp_path(f.im_id).exists() && !cfg.force {
                return Ok(false);
            }
            agp_frame(&f.scene, f.im_id, &f.camera, cfg).map(|_| true)
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::{Image, ImageSize};

    fn plane(size: ImageSize, k: &Intrinsics, tilt_deg: f64) -> DepthMap {
        // plane through (0, 0, 800 mm) with normal (0, −sin a, −cos a) (tilted about x)
        let a = tilt_deg.to_radians();
        let n = [0.0, a.sin(), a.cos()];
        let mut raw = Image::<u16, 1>::new(size);
        for v in 0..size.height {
            for u in 0..size.width {
                let d = [(u as f64 - k.cx) / k.fx, (v as f64 - k.cy) / k.fy, 1.0];
                let z = 800.0 * n[2] / (n[0] * d[0] + n[1] * d[1] + n[2] * d[2]);
                // 0.1 mm depth units, so that quantisation does not swamp the method
                raw.set(u, v, (z * 10.0).round() as u16);
            }
        }
        DepthMap::new(raw, 0.1)
    }

    #[test]
    fn normals_of_a_tilted_plane_within_two_degrees() {
        // at D435-like focal lengths (a 40° plane at 0.8 m changes by ~11 mm over 5 px)
        let size = ImageSize::new(320, 240);
        let k = Intrinsics::new(300.0, 300.0, 159.5, 119.5);
        for tilt in [0.0f64, 20.0, 40.0] {
            let d = plane(size, &k, tilt);
            let n = normals(&d, &k);
            let a = tilt.to_radians();
            let want = [0.0, -a.sin(), -a.cos()];
            let (mut worst, mut missing, mut total): (f64, usize, usize) = (0.0, 0, 0);
            for v in 10..230 {
                for u in 10..310 {
                    let m = n[v * 320 + u];
                    total += 1;
                    if m == [0.0; 3] {
                        // normalSpeed drops neighbours more than 20 mm away: steep, far
                        // parts of the plane get no normal
                        missing += 1;
                        continue;
                    }
                    let dot = f64::from(m[0]) * want[0]
                        + f64::from(m[1]) * want[1]
                        + f64::from(m[2]) * want[2];
                    worst = worst.max(dot.clamp(-1.0, 1.0).acos().to_degrees());
                }
            }
            assert!(worst < 2.0, "tilt {tilt}: worst normal error {worst}°");
            assert!(
                missing * 10 < total,
                "tilt {tilt}: {missing} of {total} without a normal"
            );
            assert_eq!(n[0], [0.0; 3]); // border
        }
    }

    #[test]
    fn normals_are_unit_length_or_zero_on_a_bumpy_surface() {
        // a surface with bumps and steps: the per-channel medians of differing normals
        // are shorter than 1 (Open3D read |n| of 0.82–1.05 before the renormalisation)
        let size = ImageSize::new(160, 120);
        let k = Intrinsics::new(150.0, 150.0, 79.5, 59.5);
        let mut raw = crate::image::Image::<u16, 1>::new(size);
        for v in 0..120 {
            for u in 0..160 {
                let z = 700.0
                    + 25.0 * ((u as f64) / 4.0).sin() * ((v as f64) / 5.0).cos()
                    + if u > 80 { 15.0 } else { 0.0 };
                raw.set(u, v, z.round() as u16);
            }
        }
        let d = DepthMap::new(raw, 1.0);
        let n = normals(&d, &k);
        let mut set = 0;
        for m in &n {
            let len = (m[0] * m[0] + m[1] * m[1] + m[2] * m[2]).sqrt();
            if *m != [0.0; 3] {
                set += 1;
                assert!((len - 1.0).abs() < 1e-5, "|n| = {len}");
            }
        }
        assert!(set > 10_000, "{set} normals");
    }

    #[test]
    fn points_back_project_and_carry_attention() {
        let size = ImageSize::new(64, 48);
        let k = Intrinsics::new(60.0, 62.0, 31.5, 23.5);
        let mut raw = Image::<u16, 1>::new(size);
        let mut att = FloatMap::new(size);
        for v in 0..48 {
            for u in 0..64 {
                raw.set(
                    u,
                    v,
                    if (u + v) % 7 == 0 {
                        0
                    } else {
                        500 + (u * 3 + v) as u16
                    },
                );
                att.set(u, v, (u as f32) / 64.0);
            }
        }
        let depth = DepthMap::new(raw, 0.5);
        let rgb = RgbImage::filled(size, 90);
        let (cloud, clean) = build(
            View {
                depth: &depth,
                rgb: &rgb,
            },
            &att,
            Some(View {
                depth: &depth,
                rgb: &rgb,
            }),
            &k,
            300,
            4,
        );
        assert_eq!(cloud.points.len(), 300);
        let clean = clean.unwrap();
        for (p, q) in cloud.points.iter().zip(&clean.points) {
            assert_eq!((p.u, p.v), (q.u, q.v));
            let z = f64::from(depth.raw.get(p.u as usize, p.v as usize)) * 0.5 / 1000.0;
            assert!(z > 0.0);
            let want = k.back_project(f64::from(p.u), f64::from(p.v), z);
            assert!(
                (f64::from(p.xyz[0]) - want.x).abs() < 1e-6
                    && (f64::from(p.xyz[1]) - want.y).abs() < 1e-6
                    && (f64::from(p.xyz[2]) - z).abs() < 1e-6
            );
            assert_eq!(p.attention, Some(att.get(p.u as usize, p.v as usize)));
        }
        // without replacement, seeded
        let mut px: Vec<(u16, u16)> = cloud.points.iter().map(|p| (p.u, p.v)).collect();
        px.sort();
        px.dedup();
        assert_eq!(px.len(), 300);
        let again = build(
            View {
                depth: &depth,
                rgb: &rgb,
            },
            &att,
            None,
            &k,
            300,
            4,
        )
        .0;
        assert_eq!(again.points.len(), 300);
        // fewer valid than asked: all of them
        let all = build(
            View {
                depth: &depth,
                rgb: &rgb,
            },
            &att,
            None,
            &k,
            100_000,
            4,
        )
        .0;
        assert_eq!(
            all.points.len(),
            depth.raw.data().iter().filter(|d| **d > 0).count()
        );
    }

    #[test]
    fn ply_header_is_exactly_as_specified() {
        let c = Cloud {
            points: vec![CloudPoint {
                xyz: [0.1, 0.2, 0.3],
                rgb: [1, 2, 3],
                normal: [0.0, 0.0, -1.0],
                attention: Some(0.5),
                u: 7,
                v: 9,
            }],
        };
        let bytes = crate::io::ply::ply_to_bytes(&to_ply(&c, vec!["ra6d agp 1".into()]));
        let header_end = bytes
            .windows(11)
            .position(|w| w == b"end_header\n")
            .unwrap()
            + 11;
        let header = std::str::from_utf8(&bytes[..header_end]).unwrap();
        assert_eq!(
            header,
            "ply\nformat binary_little_endian 1.0\ncomment ra6d agp 1\nelement vertex 1\n\
property float x\nproperty float y\nproperty float z\n\
property uchar red\nproperty uchar green\nproperty uchar blue\n\
property float nx\nproperty float ny\nproperty float nz\n\
property float attention\nproperty ushort u\nproperty ushort v\nend_header\n"
        );
        // 9 floats... : 3·4 + 3 + 3·4 + 4 + 2·2 = 35 bytes per point
        assert_eq!(bytes.len() - header_end, 35);
        let back = from_ply(
            &crate::io::ply::parse_ply(&bytes, std::path::Path::new("x.ply")).unwrap(),
            std::path::Path::new("x.ply"),
        )
        .unwrap();
        assert_eq!(back, c);
    }
}
