//! A z-buffer rasteriser for the simulator: triangles of posed meshes → a G-buffer of
//! depth (camera z, mm), normal (camera frame), colour, model-frame position, material
//! and instance per pixel, with perspective-correct interpolation; then Lambert +
//! Blinn–Phong shading from a light near the camera.
//!
//! Pixel (u, v) samples the image plane at exactly (u, v), the convention under which
//! BOP/FFB6D back-project a pixel as X = (u − cx)·z/fx. Rows are rendered in parallel
//! bands (rayon); the output does not depend on the thread count.

use crate::camera::Intrinsics;
use crate::geometry::{Mesh, Pose};
use crate::image::ImageSize;
use nalgebra::{Point3, Vector3};
use rayon::prelude::*;

/// Triangles with a vertex nearer than this (mm) are dropped (no near-plane clipping;
/// scene planes are tessellated finely enough that this never shows).
pub const NEAR_MM: f64 = 10.0;
/// Rows per parallel band.
const BAND_ROWS: usize = 8;

/// Surface class of a material: it sets shading and the depth sensor's behaviour.
pub use super::meshes::MaterialKind;

/// Shading parameters of a material class.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shading {
    /// Diffuse weight.
    pub kd: f32,
    /// Specular weight.
    pub ks: f32,
    /// Blinn–Phong exponent.
    pub shininess: f32,
    /// How much the specular colour takes the albedo (1 for metals).
    pub metallic: f32,
}

impl MaterialKind {
    /// The shading parameters of the class.
    pub fn shading(&self) -> Shading {
        match self {
            MaterialKind::Matte => Shading {
                kd: 0.95,
                ks: 0.03,
                shininess: 8.0,
                metallic: 0.0,
            },
            MaterialKind::Plastic => Shading {
                kd: 0.85,
                ks: 0.3,
                shininess: 40.0,
                metallic: 0.0,
            },
            MaterialKind::Metal => Shading {
                kd: 0.45,
                ks: 0.9,
                shininess: 60.0,
                metallic: 0.8,
            },
        }
    }

    /// A small integer code (stored per pixel).
    pub fn code(&self) -> u8 {
        match self {
            MaterialKind::Matte => 1,
            MaterialKind::Plastic => 2,
            MaterialKind::Metal => 3,
        }
    }

    /// The class of a code (unknown codes are matte).
    pub fn from_code(c: u8) -> MaterialKind {
        match c {
            2 => MaterialKind::Plastic,
            3 => MaterialKind::Metal,
            _ => MaterialKind::Matte,
        }
    }
}

/// One mesh placed in the camera frame.
#[derive(Debug, Clone, Copy)]
pub struct Instance<'a> {
    /// The mesh (mm, model frame).
    pub mesh: &'a Mesh,
    /// Material of each vertex (a face takes its first vertex's); empty: all `default`.
    pub materials: &'a [MaterialKind],
    /// Material when `materials` is empty.
    pub default_material: MaterialKind,
    /// Model → camera (mm).
    pub pose: Pose,
    /// Instance id written to the G-buffer (0 is reserved for "nothing").
    pub id: u16,
}

/// Per-pixel output of [`rasterize`]. Index `v · width + u`.
#[derive(Debug, Clone)]
pub struct GBuffer {
    /// Image size.
    pub size: ImageSize,
    /// Camera-frame z (mm); 0 where nothing was hit.
    pub depth: Vec<f32>,
    /// Unit normal in the camera frame, facing the camera.
    pub normal: Vec<[f32; 3]>,
    /// Interpolated vertex colour in [0, 1].
    pub color: Vec<[f32; 3]>,
    /// Model-frame position of the surface point (mm), for procedural textures.
    pub model_point: Vec<[f32; 3]>,
    /// Material code ([`MaterialKind::code`]); 0 where nothing was hit.
    pub material: Vec<u8>,
    /// Instance id; 0 where nothing was hit.
    pub instance: Vec<u16>,
}

impl GBuffer {
    fn empty(size: ImageSize) -> Self {
        let n = size.area();
        GBuffer {
            size,
            depth: vec![0.0; n],
            normal: vec![[0.0; 3]; n],
            color: vec![[0.0; 3]; n],
            model_point: vec![[0.0; 3]; n],
            material: vec![0; n],
            instance: vec![0; n],
        }
    }
}

/// An instance's vertices and normals in the camera frame.
type CameraVertices = (Vec<Point3<f64>>, Option<Vec<Vector3<f64>>>);

/// A triangle after projection.
struct Tri {
    inst: usize,
    v: [usize; 3],
    /// Screen coordinates.
    s: [[f64; 2]; 3],
    /// 1 / z of each vertex.
    iz: [f64; 3],
    vmin: usize,
    vmax: usize,
    area: f64,
}

/// Rasterises the instances with a z-buffer.
pub fn rasterize(instances: &[Instance<'_>], k: &Intrinsics, size: ImageSize) -> GBuffer {
    let (w, h) = (size.width, size.height);
    // camera-frame vertices, normals and projections per instance
    let cam: Vec<CameraVertices> = instances
        .par_iter()
        .map(|inst| {
            let pts: Vec<Point3<f64>> = inst
                .mesh
                .vertices
                .iter()
                .map(|p| inst.pose.transform(p))
                .collect();
            let nrm = inst.mesh.normals.as_ref().map(|ns| {
                ns.iter()
                    .map(|n| {
                        inst.pose.r * Vector3::new(f64::from(n.x), f64::from(n.y), f64::from(n.z))
                    })
                    .collect()
            });
            (pts, nrm)
        })
        .collect();
    let mut tris: Vec<Tri> = Vec::new();
    for (ii, inst) in instances.iter().enumerate() {
        let pts = &cam[ii].0;
        for f in &inst.mesh.faces {
            let v = [f[0] as usize, f[1] as usize, f[2] as usize];
            let p = [pts[v[0]], pts[v[1]], pts[v[2]]];
            if p.iter().any(|q| q.z < NEAR_MM) {
                continue;
            }
            let s = p.map(|q| {
                let (u, vv) = k.project(&q).unwrap_or((f64::NAN, f64::NAN));
                [u, vv]
            });
            let area = (s[1][0] - s[0][0]) * (s[2][1] - s[0][1])
                - (s[2][0] - s[0][0]) * (s[1][1] - s[0][1]);
            if !area.is_finite() || area.abs() < 1e-12 {
                continue;
            }
            let vlo = s.iter().map(|q| q[1]).fold(f64::INFINITY, f64::min).ceil();
            let vhi = s
                .iter()
                .map(|q| q[1])
                .fold(f64::NEG_INFINITY, f64::max)
                .floor();
            let ulo = s.iter().map(|q| q[0]).fold(f64::INFINITY, f64::min);
            let uhi = s.iter().map(|q| q[0]).fold(f64::NEG_INFINITY, f64::max);
            if vhi < 0.0 || vlo > (h - 1) as f64 || uhi < 0.0 || ulo > (w - 1) as f64 || vlo > vhi {
                continue;
            }
            tris.push(Tri {
                inst: ii,
                v,
                s,
                iz: p.map(|q| 1.0 / q.z),
                vmin: vlo.max(0.0) as usize,
                vmax: (vhi.min((h - 1) as f64)) as usize,
                area,
            });
        }
    }
    let n_bands = h.div_ceil(BAND_ROWS);
    let mut bands: Vec<Vec<u32>> = vec![Vec::new(); n_bands];
    for (ti, t) in tris.iter().enumerate() {
        for band in &mut bands[t.vmin / BAND_ROWS..=t.vmax / BAND_ROWS] {
            band.push(ti as u32);
        }
    }
    let mut g = GBuffer::empty(size);
    let band_len = BAND_ROWS * w;
    g.depth
        .par_chunks_mut(band_len)
        .zip(g.normal.par_chunks_mut(band_len))
        .zip(g.color.par_chunks_mut(band_len))
        .zip(g.model_point.par_chunks_mut(band_len))
        .zip(g.material.par_chunks_mut(band_len))
        .zip(g.instance.par_chunks_mut(band_len))
        .enumerate()
        .for_each(
            |(b, (((((depth, normal), color), mpt), material), instance))| {
                let v0 = b * BAND_ROWS;
                let v1 = (v0 + BAND_ROWS).min(h) - 1;
                for &ti in &bands[b] {
                    let t = &tris[ti as usize];
                    let inst = &instances[t.inst];
                    let mesh = inst.mesh;
                    let pts = &cam[t.inst].0;
                    let face_n = {
                        let (a, bb, c) = (pts[t.v[0]], pts[t.v[1]], pts[t.v[2]]);
                        (bb - a).cross(&(c - a)).normalize()
                    };
                    let mat = inst
                        .materials
                        .get(t.v[0])
                        .copied()
                        .unwrap_or(inst.default_material)
                        .code();
                    let ulo =
                        t.s.iter()
                            .map(|q| q[0])
                            .fold(f64::INFINITY, f64::min)
                            .ceil()
                            .max(0.0) as usize;
                    let uhi =
                        t.s.iter()
                            .map(|q| q[0])
                            .fold(f64::NEG_INFINITY, f64::max)
                            .floor()
                            .min((w - 1) as f64);
                    if uhi < 0.0 {
                        continue;
                    }
                    let uhi = uhi as usize;
                    for v in t.vmin.max(v0)..=t.vmax.min(v1) {
                        let y = v as f64;
                        for u in ulo..=uhi {
                            let x = u as f64;
                            let s = &t.s;
                            let l0 = ((s[1][0] - x) * (s[2][1] - y)
                                - (s[2][0] - x) * (s[1][1] - y))
                                / t.area;
                            let l1 = ((s[2][0] - x) * (s[0][1] - y)
                                - (s[0][0] - x) * (s[2][1] - y))
                                / t.area;
                            let l2 = 1.0 - l0 - l1;
                            if l0 < 0.0 || l1 < 0.0 || l2 < 0.0 {
                                continue;
                            }
                            let izs = l0 * t.iz[0] + l1 * t.iz[1] + l2 * t.iz[2];
                            let z = 1.0 / izs;
                            let i = (v - v0) * w + u;
                            let zf = z as f32;
                            if depth[i] != 0.0 && zf >= depth[i] {
                                continue;
                            }
                            // perspective-correct weights
                            let pw = [l0 * t.iz[0] / izs, l1 * t.iz[1] / izs, l2 * t.iz[2] / izs];
                            depth[i] = zf;
                            instance[i] = inst.id;
                            material[i] = mat;
                            let lerp3 = |a: [f64; 3], bb: [f64; 3], c: [f64; 3]| {
                                [0, 1, 2]
                                    .map(|k| (pw[0] * a[k] + pw[1] * bb[k] + pw[2] * c[k]) as f32)
                            };
                            let mp = |vi: usize| {
                                let p = mesh.vertices[vi];
                                [p.x, p.y, p.z]
                            };
                            mpt[i] = lerp3(mp(t.v[0]), mp(t.v[1]), mp(t.v[2]));
                            color[i] = match &mesh.colors {
                                Some(c) => {
                                    let cc = |vi: usize| c[vi].map(|x| f64::from(x) / 255.0);
                                    lerp3(cc(t.v[0]), cc(t.v[1]), cc(t.v[2]))
                                }
                                None => [0.7; 3],
                            };
                            let mut n = match &cam[t.inst].1 {
                                Some(ns) => {
                                    let nn = |vi: usize| [ns[vi].x, ns[vi].y, ns[vi].z];
                                    let m = lerp3(nn(t.v[0]), nn(t.v[1]), nn(t.v[2]));
                                    let m = Vector3::new(
                                        f64::from(m[0]),
                                        f64::from(m[1]),
                                        f64::from(m[2]),
                                    );
                                    if m.norm() > 1e-9 {
                                        m.normalize()
                                    } else {
                                        face_n
                                    }
                                }
                                None => face_n,
                            };
                            // face the camera (two-sided surfaces)
                            let view = Vector3::new(x - k.cx, y - k.cy, k.fx) * -1.0;
                            if n.dot(&view) < 0.0 {
                                n = -n;
                            }
                            normal[i] = [n.x as f32, n.y as f32, n.z as f32];
                        }
                    }
                }
            },
        );
    g
}

/// Lighting of [`shade`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Light {
    /// Light position in the camera frame (mm): near the camera, like an on-board emitter
    /// or a lamp beside it.
    pub position: [f64; 3],
    /// Diffuse intensity at [`Light::reference_mm`].
    pub intensity: f64,
    /// Distance at which the intensity is `intensity` (inverse-square beyond, clamped).
    pub reference_mm: f64,
    /// Ambient term.
    pub ambient: f64,
}

impl Default for Light {
    fn default() -> Self {
        Light {
            position: [120.0, -150.0, 0.0],
            intensity: 0.5,
            reference_mm: 750.0,
            ambient: 0.35,
        }
    }
}

/// Shades a G-buffer with per-pixel albedo (linear [0, 1] RGB); background pixels
/// (nothing hit) get `background`.
pub fn shade(
    g: &GBuffer,
    albedo: &[[f32; 3]],
    k: &Intrinsics,
    light: &Light,
    background: [f32; 3],
) -> Vec<[f32; 3]> {
    let w = g.size.width;
    (0..g.size.area())
        .into_par_iter()
        .map(|i| {
            if g.instance[i] == 0 {
                return background;
            }
            let (u, v) = ((i % w) as f64, (i / w) as f64);
            let z = f64::from(g.depth[i]);
            let p = k.back_project(u, v, z).coords;
            let n = Vector3::new(
                f64::from(g.normal[i][0]),
                f64::from(g.normal[i][1]),
                f64::from(g.normal[i][2]),
            );
            let lp = Vector3::from(light.position);
            let to_l = lp - p;
            let dist = to_l.norm().max(1.0);
            let l = to_l / dist;
            let view = (-p).normalize();
            let half = (l + view).normalize();
            let s = MaterialKind::from_code(g.material[i]).shading();
            let fall = (light.reference_mm / dist).powi(2).min(1.3);
            let diff = n.dot(&l).max(0.0) * fall * light.intensity;
            let spec = n.dot(&half).max(0.0).powf(f64::from(s.shininess)) * fall * light.intensity;
            let a = albedo[i];
            [0, 1, 2].map(|c| {
                let al = f64::from(a[c]);
                let spec_col = f64::from(s.metallic) * al + (1.0 - f64::from(s.metallic));
                (al * (light.ambient + f64::from(s.kd) * diff) + f64::from(s.ks) * spec * spec_col)
                    as f32
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix3;

    fn quad(z: f64, half: f64) -> Mesh {
        Mesh {
            vertices: vec![
                Point3::new(-half, -half, 0.0),
                Point3::new(half, -half, 0.0),
                Point3::new(half, half, 0.0),
                Point3::new(-half, half, 0.0),
            ],
            faces: vec![[0, 1, 2], [0, 2, 3]],
            colors: Some(vec![[255, 0, 0], [0, 255, 0], [0, 0, 255], [255, 255, 255]]),
            normals: None,
        }
        .translated(z)
    }

    trait Tr {
        fn translated(self, z: f64) -> Self;
    }
    impl Tr for Mesh {
        fn translated(mut self, z: f64) -> Self {
            for v in &mut self.vertices {
                v.z += z;
            }
            self
        }
    }

    #[test]
    fn depth_of_a_tilted_plane_is_exact_and_nearest_wins() {
        let k = Intrinsics::new(100.0, 100.0, 31.5, 23.5);
        let size = ImageSize::new(64, 48);
        // plane through (0,0,500) tilted about x by 30°
        let r = *nalgebra::Rotation3::from_axis_angle(&Vector3::x_axis(), 0.5).matrix();
        let far = quad(0.0, 400.0);
        let near = quad(0.0, 20.0);
        let inst = [
            Instance {
                mesh: &far,
                materials: &[],
                default_material: MaterialKind::Matte,
                pose: Pose::new(r, Vector3::new(0.0, 0.0, 500.0)),
                id: 1,
            },
            Instance {
                mesh: &near,
                materials: &[],
                default_material: MaterialKind::Metal,
                pose: Pose::new(Matrix3::identity(), Vector3::new(0.0, 0.0, 300.0)),
                id: 2,
            },
        ];
        let g = rasterize(&inst, &k, size);
        let n = Vector3::new(0.0, -0.5f64.sin(), 0.5f64.cos()); // plane normal (rotated z)
        for v in 0..48 {
            for u in 0..64 {
                let i = v * 64 + u;
                if g.instance[i] == 1 {
                    // ray (u, v) hits the plane n·(X − (0,0,500)) = 0 at z:
                    let d = Vector3::new((u as f64 - k.cx) / k.fx, (v as f64 - k.cy) / k.fy, 1.0);
                    let z = n.dot(&Vector3::new(0.0, 0.0, 500.0)) / n.dot(&d);
                    assert!((f64::from(g.depth[i]) - z).abs() < 1e-3 * z, "{u},{v}");
                }
            }
        }
        // the near quad covers the centre: ±20 mm at 300 mm = ±6.67 px around (31.5, 23.5)
        let c = 23 * 64 + 31;
        assert_eq!(g.instance[c], 2);
        assert_eq!(g.depth[c], 300.0);
        assert_eq!(MaterialKind::from_code(g.material[c]), MaterialKind::Metal);
        assert_eq!(g.instance[23 * 64 + 45], 1);
    }

    #[test]
    fn output_does_not_depend_on_threads() {
        let k = Intrinsics::new(100.0, 100.0, 31.5, 23.5);
        let m = quad(0.0, 50.0);
        let inst = [Instance {
            mesh: &m,
            materials: &[],
            default_material: MaterialKind::Plastic,
            pose: Pose::new(Matrix3::identity(), Vector3::new(5.0, 3.0, 400.0)),
            id: 1,
        }];
        let a = rasterize(&inst, &k, ImageSize::new(64, 48));
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let b = pool.install(|| rasterize(&inst, &k, ImageSize::new(64, 48)));
        assert_eq!(a.depth, b.depth);
        assert_eq!(a.color, b.color);
    }
}
