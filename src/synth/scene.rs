//! Scene composition for one synthetic frame: a turntable capture. The camera stands
//! still on a sphere cap around the object (elevation, distance and roll vary per
//! frame); the target turns on the table; behind it a wall. Train frames have plain
//! backgrounds; test frames a textured table and distractors that may occlude the target.
//!
//! World frame: metres are not used here — everything is in mm, table top at z = 0,
//! turntable axis the world z axis, wall on the far side of the object from the camera.

use super::meshes::{self, MaterialKind};
use super::noise;
use crate::camera::Intrinsics;
use crate::geometry::{Mesh, Pose};
use crate::image::ImageSize;
use nalgebra::{Matrix3, Rotation3, Vector3};

/// D435-like colour intrinsics at 640×480 (px); other sizes scale them.
pub const D435_FX: f64 = 615.0;
/// Principal point at 640×480.
pub const D435_CX: f64 = 319.5;
/// Principal point at 640×480.
pub const D435_CY: f64 = 239.5;

/// Intrinsics for an image size, scaled from the 640×480 D435-like ones.
pub fn intrinsics_for(size: ImageSize) -> Intrinsics {
    let s = size.width as f64 / 640.0;
    let sy = size.height as f64 / 480.0;
    Intrinsics::new(
        D435_FX * s,
        D435_FX * sy,
        (D435_CX + 0.5) * s - 0.5,
        (D435_CY + 0.5) * sy - 0.5,
    )
}

/// The split's style.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SplitKind {
    /// Plain backgrounds, no distractors.
    Train,
    /// Cluttered: textured table, distractors, occlusion.
    Test,
}

/// How a surface gets its albedo.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Texture {
    /// Interpolated vertex colours.
    Vertex,
    /// Table top: kind (0 plain, 1 wood, 2 tiles, 3 cloth), base colour, seed.
    Table(u8, [f32; 3], u64),
    /// Wall: base colour, seed.
    Wall([f32; 3], u64),
}

/// An object of the dataset (target or distractor).
#[derive(Debug, Clone)]
pub struct Asset {
    /// BOP object id.
    pub obj_id: u32,
    /// Name.
    pub name: String,
    /// Mesh (mm, model frame).
    pub mesh: Mesh,
    /// Per-vertex material (empty: `default_material`).
    pub materials: Vec<MaterialKind>,
    /// Material when `materials` is empty.
    pub default_material: MaterialKind,
    /// Symmetric (ADD-S).
    pub symmetric: bool,
}

/// One placed object in the world.
#[derive(Debug, Clone)]
pub struct Placed {
    /// Index into the frame's meshes: `Target`, `Other(i)` (an asset), `Prim(i)`.
    pub source: Source,
    /// Model → world (mm).
    pub pose: Pose,
    /// Albedo source.
    pub texture: Texture,
    /// Material when the source has none per vertex.
    pub material: MaterialKind,
}

/// Where a placed mesh comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// The target asset.
    Target,
    /// Another asset, as a distractor.
    Other(usize),
    /// A primitive of the frame ([`Frame::primitives`]).
    Prim(usize),
    /// The table plane.
    Table,
    /// The wall plane.
    Wall,
}

/// Everything to render one frame.
#[derive(Debug, Clone)]
pub struct Frame {
    /// Intrinsics.
    pub k: Intrinsics,
    /// World → camera (mm).
    pub world_to_cam: Pose,
    /// Model → camera of the target (the GT pose).
    pub target_pose: Pose,
    /// Placed surfaces; the target is first.
    pub placed: Vec<Placed>,
    /// Distractor primitives made for this frame.
    pub primitives: Vec<Mesh>,
    /// Light position in the camera frame (mm).
    pub light: [f64; 3],
    /// Aerosol level drawn for the frame (before the global multiplier).
    pub level: f64,
}

/// A flat grid in the model xy plane (z = 0), `nx`×`ny` cells, normals +z.
pub fn plane_mesh(x0: f64, x1: f64, y0: f64, y1: f64, nx: usize, ny: usize) -> Mesh {
    let mut m = Mesh {
        normals: Some(Vec::new()),
        colors: None,
        ..Mesh::default()
    };
    for j in 0..=ny {
        for i in 0..=nx {
            let x = x0 + (x1 - x0) * i as f64 / nx as f64;
            let y = y0 + (y1 - y0) * j as f64 / ny as f64;
            m.vertices.push(nalgebra::Point3::new(x, y, 0.0));
            if let Some(n) = m.normals.as_mut() {
                n.push(nalgebra::Vector3::new(0.0, 0.0, 1.0));
            }
        }
    }
    let id = |i: usize, j: usize| (j * (nx + 1) + i) as u32;
    for j in 0..ny {
        for i in 0..nx {
            m.faces.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            m.faces.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    m
}

/// A deterministic random source for one frame.
pub struct Draw {
    seed: u64,
    n: u64,
}

impl Draw {
    /// A source from a seed.
    pub fn new(seed: u64) -> Self {
        Draw { seed, n: 0 }
    }

    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        self.n += 1;
        lo + (hi - lo) * noise::unit(noise::hash(self.seed, &[self.n]))
    }

    /// An integer in [0, n).
    pub fn index(&mut self, n: usize) -> usize {
        ((self.uniform(0.0, 1.0) * n as f64) as usize).min(n.saturating_sub(1))
    }

    /// A fresh seed.
    pub fn seed(&mut self) -> u64 {
        self.n += 1;
        noise::hash(self.seed, &[self.n, 0xABCD])
    }
}

/// Model → world for an asset standing on the table at `(x, y)` turned by `theta` about z.
fn stand(mesh: &Mesh, x: f64, y: f64, theta: f64) -> Pose {
    let (cx, cy, min_z) = mesh
        .aabb()
        .map_or((0.0, 0.0, 0.0), |b| (b.center().x, b.center().y, b.min.z));
    let r = *Rotation3::from_axis_angle(&Vector3::z_axis(), theta).matrix();
    // rotate about the bbox centre's vertical axis, then put the base on the table
    let t = Vector3::new(x, y, -min_z) - r * Vector3::new(cx, cy, 0.0);
    Pose::new(r, t)
}

/// Composes frame `im` of a scene: camera on the sphere cap, target turned on the table,
/// background and (test) distractors: primitives and the other target objects, each of
/// those at most once.
pub fn compose(
    kind: SplitKind,
    target: &Asset,
    others: &[&Asset],
    size: ImageSize,
    seed: u64,
) -> Frame {
    let mut d = Draw::new(seed);
    let k = intrinsics_for(size);
    let elevation = d.uniform(15.0, 60.0).to_radians();
    let distance = d.uniform(450.0, 1000.0);
    let theta = d.uniform(0.0, std::f64::consts::TAU);
    let roll = d.uniform(-15.0, 15.0).to_radians();
    let target_pose_w = stand(&target.mesh, 0.0, 0.0, theta);
    let centre_h = target.mesh.aabb().map_or(0.0, |b| b.size().z / 2.0);
    let look_at = Vector3::new(
        d.uniform(-15.0, 15.0),
        d.uniform(-15.0, 15.0),
        centre_h + d.uniform(-15.0, 15.0),
    );
    // camera on the −y side looking towards +y (the wall)
    let eye = Vector3::new(0.0, -distance * elevation.cos(), distance * elevation.sin())
        + Vector3::new(0.0, 0.0, centre_h);
    let zc = (look_at - eye).normalize();
    let xc = zc.cross(&Vector3::z()).normalize();
    let yc = zc.cross(&xc);
    let r_w2c0 = Matrix3::from_rows(&[xc.transpose(), yc.transpose(), zc.transpose()]);
    let r_w2c = Rotation3::from_axis_angle(&Vector3::z_axis(), roll).matrix() * r_w2c0;
    let world_to_cam = Pose::new(r_w2c, -(r_w2c * eye));

    let mut placed = vec![Placed {
        source: Source::Target,
        pose: target_pose_w,
        texture: Texture::Vertex,
        material: target.default_material,
    }];
    let wall_y = d.uniform(700.0, 1300.0);
    let (table_tex, wall_tex) = match kind {
        SplitKind::Train => {
            let g = d.uniform(0.4, 0.6) as f32;
            let tint = [
                g,
                g * d.uniform(0.95, 1.02) as f32,
                g * d.uniform(0.88, 1.0) as f32,
            ];
            let w = d.uniform(0.35, 0.5) as f32;
            (
                Texture::Table(0, tint, d.seed()),
                Texture::Wall([w, w, w * 0.97], d.seed()),
            )
        }
        SplitKind::Test => {
            let kind = 1 + d.index(3) as u8;
            let base = [
                d.uniform(0.3, 0.55) as f32,
                d.uniform(0.25, 0.5) as f32,
                d.uniform(0.15, 0.4) as f32,
            ];
            let w = d.uniform(0.35, 0.5) as f32;
            (
                Texture::Table(kind, base, d.seed()),
                Texture::Wall([w, w * 0.98, w * 0.9], d.seed()),
            )
        }
    };
    placed.push(Placed {
        source: Source::Table,
        pose: Pose::identity(),
        texture: table_tex,
        material: MaterialKind::Matte,
    });
    let wall_pose = Pose::new(
        *Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2).matrix(),
        Vector3::new(0.0, wall_y, 0.0),
    );
    placed.push(Placed {
        source: Source::Wall,
        pose: wall_pose,
        texture: wall_tex,
        material: MaterialKind::Matte,
    });
    let mut primitives = Vec::new();
    // each other target object at most once per frame (BOP: one instance per object)
    let mut unused: Vec<usize> = (0..others.len()).collect();
    if kind == SplitKind::Test {
        let n = 3 + d.index(4);
        let target_r = target
            .mesh
            .aabb()
            .map_or(80.0, |b| 0.5 * b.size().x.hypot(b.size().y));
        for _ in 0..n {
            // around the target; some on the camera side for partial occlusion
            let ang = if d.uniform(0.0, 1.0) < 0.3 {
                -std::f64::consts::FRAC_PI_2 + d.uniform(-0.5, 0.5)
            } else {
                d.uniform(0.0, std::f64::consts::TAU)
            };
            let rad = target_r + d.uniform(40.0, 220.0);
            let (x, y) = (rad * ang.cos(), rad * ang.sin());
            let turn = d.uniform(0.0, std::f64::consts::TAU);
            if !unused.is_empty() && d.uniform(0.0, 1.0) < 0.35 {
                let i = unused.remove(d.index(unused.len()));
                placed.push(Placed {
                    source: Source::Other(i),
                    pose: stand(&others[i].mesh, x, y, turn),
                    texture: Texture::Vertex,
                    material: others[i].default_material,
                });
            } else {
                let col = [
                    d.uniform(30.0, 230.0) as u8,
                    d.uniform(30.0, 230.0) as u8,
                    d.uniform(30.0, 230.0) as u8,
                ];
                let mesh = match d.index(4) {
                    0 => meshes::box_mesh(
                        [
                            d.uniform(40.0, 120.0),
                            d.uniform(40.0, 120.0),
                            d.uniform(30.0, 160.0),
                        ],
                        col,
                    ),
                    1 => meshes::cylinder_mesh(d.uniform(20.0, 50.0), d.uniform(40.0, 180.0), col),
                    2 => meshes::sphere_mesh(d.uniform(25.0, 60.0), col),
                    _ => meshes::torus_mesh(d.uniform(35.0, 60.0), d.uniform(8.0, 18.0), col),
                };
                let material = if d.uniform(0.0, 1.0) < 0.5 {
                    MaterialKind::Plastic
                } else {
                    MaterialKind::Matte
                };
                placed.push(Placed {
                    source: Source::Prim(primitives.len()),
                    pose: stand(&mesh, x, y, turn),
                    texture: Texture::Vertex,
                    material,
                });
                primitives.push(mesh);
            }
        }
    }
    let light = [
        d.uniform(60.0, 200.0),
        d.uniform(-220.0, -80.0),
        d.uniform(-50.0, 50.0),
    ];
    let level = d.uniform(0.0, 1.0);
    Frame {
        k,
        world_to_cam,
        target_pose: world_to_cam.compose(&target_pose_w),
        placed,
        primitives,
        light,
        level,
    }
}

/// The albedo of a procedural texture at a model-frame point (mm).
pub fn texture_albedo(tex: &Texture, p: [f32; 3], vertex_color: [f32; 3]) -> [f32; 3] {
    let (x, y) = (f64::from(p[0]), f64::from(p[1]));
    match *tex {
        Texture::Vertex => vertex_color,
        Texture::Table(kind, base, seed) => {
            let n = noise::fbm2(seed, x / 60.0, y / 60.0, 4, 0.5);
            let f = match kind {
                0 => 0.96 + 0.08 * n,
                1 => {
                    // wood: rings along y warped by noise
                    let warp = noise::fbm2(seed ^ 1, x / 300.0, y / 40.0, 3, 0.5);
                    let ring = ((y / 9.0 + 6.0 * warp).sin() * 0.5 + 0.5).powf(3.0);
                    0.75 + 0.35 * ring + 0.1 * (n - 0.5)
                }
                2 => {
                    // tiles with grout lines every 150 mm
                    let gx = (x.rem_euclid(150.0) < 6.0) || (y.rem_euclid(150.0) < 6.0);
                    let tile = noise::unit(noise::hash(
                        seed,
                        &[
                            (x / 150.0).floor() as i64 as u64,
                            (y / 150.0).floor() as i64 as u64,
                        ],
                    ));
                    if gx {
                        0.45
                    } else {
                        0.85 + 0.3 * tile + 0.06 * (n - 0.5)
                    }
                }
                _ => {
                    // cloth: fine checker weave and blotches
                    let weave = if ((x / 8.0).floor() as i64 + (y / 8.0).floor() as i64) % 2 == 0 {
                        1.0
                    } else {
                        0.86
                    };
                    weave * (0.8 + 0.4 * n)
                }
            };
            base.map(|c| (f64::from(c) * f).clamp(0.0, 1.0) as f32)
        }
        Texture::Wall(base, seed) => {
            // the wall's model y is the height above the table
            let n = noise::fbm2(seed, x / 400.0, y / 400.0, 3, 0.5);
            let g = 0.92 + 0.16 * n - 0.00008 * y;
            base.map(|c| (f64::from(c) * g).clamp(0.0, 1.0) as f32)
        }
    }
}
