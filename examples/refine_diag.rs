//! What limits `ra6d refine`: for every estimate of a results CSV that has a ground-truth
//! instance of its object in its image, the fit (inliers, free-space violations, score)
//! of the estimate and of the ground-truth pose, the ADD(-S) error of the estimate, and
//! the ADD(-S) error where a local refinement from the ground truth ends. A failure whose
//! ground truth scores higher than the estimate is the search's (it did not reach the
//! right basin); one whose ground truth scores lower is the objective's.
//!
//!     cargo run --release --example refine_diag -- DATASET SPLIT CONDITION REFINED.csv > diag.csv

use ra6d::dataset::bop::read_scene_gt;
use ra6d::dataset::results::{read_estimates, RotationCheck};
use ra6d::dataset::{Condition, Dataset};
use ra6d::geometry::pose::Pose;
use ra6d::metrics::ModelPoints;
use ra6d::refine::{refine, RefineConfig, RefineFrame, RefineModel};
use std::collections::BTreeMap;
use std::path::Path;

type Res<T> = Result<T, Box<dyn std::error::Error>>;

/// ADD, or ADD-S for a symmetric object, over the refinement's surface samples.
fn add(points: &ModelPoints, a: &Pose, b: &Pose, symmetric: bool) -> f64 {
    if symmetric {
        points.adds(a, b)
    } else {
        points.add(a, b)
    }
}

fn main() -> Res<()> {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let [dataset, split, cond, csv] = &a[..] else {
        return Err("refine_diag DATASET SPLIT CONDITION ESTIMATES.csv".into());
    };
    let cond = if cond == "aerosol" {
        Condition::Aerosol
    } else {
        Condition::Clean
    };
    let ds = Dataset::open(Path::new(dataset))?;
    let estimates = read_estimates(Path::new(csv), RotationCheck::Strict)?.estimates;
    let info = ra6d::dataset::bop::read_models_info(&ds.models_info_path())?;
    let cfg = RefineConfig::default();
    let mut models: BTreeMap<u32, (RefineModel, ModelPoints)> = BTreeMap::new();
    for (id, mi) in &info {
        let mesh = ra6d::io::mesh::load_mesh(&ds.mesh_path(*id))?;
        let m = RefineModel::new(&mesh, mi.diameter, cfg.samples, u64::from(*id))
            .map_err(|e| e.message.clone())?;
        let pts = ModelPoints::new(m.samples().0.to_vec());
        models.insert(*id, (m, pts));
    }
    let frames: BTreeMap<(u32, u32), ra6d::dataset::FrameRef> = ds
        .frames(split, &[])?
        .into_iter()
        .map(|f| ((f.scene.id, f.im_id), f))
        .collect();
    let mut gts: BTreeMap<u32, BTreeMap<u32, Vec<ra6d::dataset::bop::GtEntry>>> = BTreeMap::new();
    println!("scene,im,obj,est_inl,est_viol,est_score,gt_inl,gt_viol,gt_score,err,gt_local_err,diam,rot_deg,t_mm");
    let mut cache: Option<((u32, u32), ra6d::image::DepthMap, ra6d::camera::Intrinsics)> = None;
    for e in &estimates {
        let key = (e.scene_id, e.im_id);
        let Some(fr) = frames.get(&key) else { continue };
        if let std::collections::btree_map::Entry::Vacant(v) = gts.entry(e.scene_id) {
            v.insert(read_scene_gt(&fr.scene.gt_path())?);
        }
        let Some(g) = gts[&e.scene_id]
            .get(&e.im_id)
            .and_then(|l| l.iter().find(|g| g.obj_id == e.obj_id))
        else {
            continue;
        };
        let gt = Pose::from_bop(&g.cam_r_m2c, &g.cam_t_m2c);
        if cache.as_ref().is_none_or(|c| c.0 != key) {
            let depth = ra6d::io::png::read_depth(
                &fr.scene.depth_path(cond, fr.im_id),
                fr.camera.depth_scale,
            )?;
            let k = fr.camera.intrinsics_of(&fr.scene.camera_path(), fr.im_id)?;
            cache = Some((key, depth, k));
        }
        let (_, depth, k) = cache.as_ref().expect("just filled");
        let frame = RefineFrame {
            depth,
            k,
            reliability: None,
        };
        let (m, pts) = &models[&e.obj_id];
        let sym = info[&e.obj_id].is_symmetric();
        let re = refine(m, &e.pose, &frame, &cfg);
        let rg = refine(m, &gt, &frame, &cfg);
        println!(
            "{},{},{},{},{},{},{},{},{},{:.2},{:.2},{:.1},{:.1},{:.1}",
            e.scene_id,
            e.im_id,
            e.obj_id,
            re.before.inliers,
            re.before.violations,
            re.before.score(),
            rg.before.inliers,
            rg.before.violations,
            rg.before.score(),
            add(pts, &e.pose, &gt, sym),
            add(pts, &rg.pose, &gt, sym),
            m.diameter,
            (((e.pose.r.transpose() * gt.r).trace() - 1.0) / 2.0)
                .clamp(-1.0, 1.0)
                .acos()
                .to_degrees(),
            (e.pose.t - gt.t).norm()
        );
    }
    Ok(())
}
