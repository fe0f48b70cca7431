//! Tests of the network, its inputs, losses, training and saving (tiny configs).

use super::config::PoseNetConfig;
use super::data::{self, Frame, ObjectSet, View};
use super::net::{stride_size, PoseNet};
use super::train::{distill_loss, distill_weights, kp_losses, seg_weights};
use crate::camera::Intrinsics;
use crate::geometry::Pose;
use crate::image::{DepthMap, Image, ImageSize, RgbImage};
use burn::module::Module;
use burn::tensor::{Device, Tensor, TensorData};
use nalgebra::{Matrix3, Vector3};

/// A 160×120 frame: a table plane at 0.8 m and a 0.1 m box on it at the centre,
/// class 1 on the box, with a textured colour.
fn frame() -> (View, Frame, Intrinsics) {
    let size = ImageSize::new(160, 120);
    let k = Intrinsics::new(150.0, 150.0, 80.0, 60.0);
    let mut depth = Image::<u16, 1>::new(size);
    let mut rgb = RgbImage::new(size);
    let mut labels = vec![0u8; size.area()];
    for v in 0..120 {
        for u in 0..160 {
            let on_box = (60..100).contains(&u) && (40..80).contains(&v);
            let z = if on_box { 700 } else { 800 + (v as u16) / 4 };
            depth.set(u, v, z);
            let c = if on_box {
                [200, (u * 3 % 256) as u8, 40]
            } else {
                [((u + v) % 64) as u8 + 60, 90, 120]
            };
            rgb.pixel_mut(u, v).copy_from_slice(&c);
            if on_box {
                labels[v * 160 + u] = 1;
            }
        }
    }
    let cfg = PoseNetConfig::tiny();
    let view = View {
        depth: DepthMap::new(depth, 1.0),
        image: data::network_image(&rgb, cfg.image_scale),
        attention: Some(crate::image::FloatMap::filled(
            data::network_size(size, cfg.image_scale),
            0.5,
        )),
    };
    let fr = Frame {
        scene_id: 1,
        im_id: 0,
        k,
        labels,
        poses: vec![(
            1,
            Pose::new(Matrix3::identity(), Vector3::new(0.0, 0.0, 700.0)),
        )],
    };
    (view, fr, k)
}

fn objects() -> ObjectSet {
    ObjectSet {
        ids: vec![5],
        keypoints: vec![(0..8)
            .map(|i| [0.01 * i as f64, -0.02, 0.03 - 0.005 * i as f64])
            .collect()],
        centres: vec![[0.0, 0.0, 0.0]],
        diameters: vec![0.1],
        fragments: Vec::new(),
        surfaces: Vec::new(),
    }
}

fn sample(seed: u64, attention: bool) -> (data::Sample, data::Targets) {
    let cfg = PoseNetConfig::tiny();
    let (view, fr, k) = frame();
    let mut rng = data::rng_for(seed, 0, 0);
    let px = data::choose_pixels(&view.depth, None, cfg.points, &mut rng).unwrap();
    let s = data::build_sample(&cfg, &view, &k, &px, &fr.labels, attention, [0.0; 3]);
    let t = data::targets(&s, &fr, &objects());
    (s, t)
}

#[test]
fn every_block_has_the_expected_shape() {
    let cfg = PoseNetConfig::tiny();
    let dev = Device::flex();
    dev.seed(1);
    let (s, _) = sample(0, true);
    let (s2, _) = sample(1, true);
    assert_eq!(s.feats.len(), cfg.points * 10);
    let net = PoseNet::new(&cfg, 10, 3, &dev);
    let input = data::batch(&[&s, &s2], &dev);
    let sizes = cfg.level_sizes();
    assert_eq!(input.rgb.dims(), [2, 3, 15, 20]);
    for l in 0..4 {
        assert_eq!(input.relpos[l].dims(), [2 * sizes[l] * cfg.knn, 10]);
        assert_eq!(input.neigh[l].dims(), [2 * sizes[l] * cfg.knn]);
        assert_eq!(input.sub[l].dims(), [2 * sizes[l + 1] * cfg.knn]);
        assert_eq!(input.interp[l].dims(), [2 * sizes[l]]);
    }
    let grid = |st: usize| stride_size(15, st) * stride_size(20, st);
    assert_eq!(input.enc_p2r[0].dims(), [2 * grid(4)]);
    assert_eq!(input.dec_p2r[3].dims(), [2 * 15 * 20]);
    let out = net.forward(&input);
    assert_eq!(out.seg.dims(), [2 * cfg.points, 3]);
    assert_eq!(out.kp.dims(), [2 * cfg.points, 24]);
    assert_eq!(out.ctr.dims(), [2 * cfg.points, 3]);
    let w = cfg.point_widths;
    for (l, f) in out.features.iter().enumerate() {
        assert_eq!(f.dims(), [2 * sizes[l + 1], 2 * w[l]], "level {}", l + 1);
    }
    let v: Vec<f32> = out.seg.into_data().convert::<f32>().try_into_vec().unwrap();
    assert!(v.iter().all(|x| x.is_finite()));
}

#[test]
fn batching_offsets_indices_by_sample() {
    let dev = Device::flex();
    let (s, _) = sample(0, false);
    let (s2, _) = sample(1, false);
    let input = data::batch(&[&s, &s2], &dev);
    let sizes = PoseNetConfig::tiny().level_sizes();
    let v: Vec<i64> = input.interp[0]
        .clone()
        .into_data()
        .convert::<i64>()
        .try_into_vec()
        .unwrap();
    assert_eq!(
        v[sizes[0]],
        i64::from(s2.pyramid.interp[0][0]) + sizes[1] as i64
    );
    let c: Vec<i64> = input
        .choose
        .clone()
        .into_data()
        .convert::<i64>()
        .try_into_vec()
        .unwrap();
    assert_eq!(c[sizes[0] + 3], i64::from(s2.choose[3]) + 300);
}

#[test]
fn fusion_gather_picks_the_nearest_pixels() {
    // a 4-pixel row at x = 0, .1, .2, .3 (z = 1); points at x = .04 and .28:
    // the 2 nearest pixels of the first are 0 and 1, of the second 3 and 2.
    use super::pyramid::{PixelGrid, Pyramid};
    let g = PixelGrid {
        width: 4,
        height: 1,
        xyz: (0..4).map(|i| [i as f32 * 0.1, 0.0, 1.0]).collect(),
    };
    let grids = [&g, &g, &g, &g];
    let xyz = vec![
        [0.04, 0.0, 1.0],
        [0.28, 0.0, 1.0],
        [0.5, 0.0, 1.0],
        [0.6, 0.0, 1.0],
    ];
    let p = Pyramid::build(&xyz, [4, 2, 1, 1, 1], 2, grids, grids);
    // decoder stage 3 pairs level 0 with the pixels
    assert_eq!(&p.dec_r2p[3][0..2], &[0, 1]);
    assert_eq!(&p.dec_r2p[3][2..4], &[3, 2]);
    // the gather itself: pixel features = pixel index; max-pool over the neighbours
    let dev = Device::flex();
    let feats: Tensor<2> =
        Tensor::from_data(TensorData::new(vec![0f32, 1.0, 2.0, 3.0], [4, 1]), &dev);
    let idx: Vec<i64> = p.dec_r2p[3].iter().map(|&i| i64::from(i)).collect();
    let idx = Tensor::from_data(TensorData::new(idx, [8]), &dev);
    let pooled = super::net::gather_max(feats, idx, 2);
    let v: Vec<f32> = pooled.into_data().convert::<f32>().try_into_vec().unwrap();
    assert_eq!(&v[..2], &[1.0, 3.0]);
    // point → pixel: every pixel takes its nearest point (x = 0.04 for pixels 0 and 1)
    assert_eq!(p.dec_p2r[3], vec![0, 0, 1, 1]);
}

#[test]
fn distillation_is_zero_for_equal_features_and_trains_only_the_student() {
    use burn::optim::{AdamConfig, GradientsParams};
    let cfg = PoseNetConfig::tiny();
    let base = Device::flex();
    base.seed(3);
    let ad = base.clone().autodiff();
    let (s, _) = sample(0, false);
    let teacher = PoseNet::new(&cfg, 9, 2, &base);
    let before: Vec<f32> = fingerprint(&teacher);
    // a student identical to the teacher gives the same features: loss 0
    let dir = tempfile::tempdir().unwrap();
    super::model::save(dir.path(), &info_for(&cfg, 9), &teacher).unwrap();
    let (_, student) = super::model::load(dir.path(), &ad).unwrap();
    let t_out = teacher.forward(&data::batch(&[&s], &base));
    let s_out = student.valid().forward(&data::batch(&[&s], &base));
    let n1 = cfg.level_sizes()[1];
    let w = Tensor::<1>::from_data(TensorData::new(vec![1f32; n1], [n1]), &base);
    let l0: f32 =
        distill_loss(s_out.features[0].clone(), t_out.features[0].clone(), w).into_scalar();
    assert!(l0.abs() < 1e-5, "loss of identical features = {l0}");
    // in training mode (batch statistics) the features differ; the gradient reaches
    // the student's parameters, and a step leaves the teacher untouched
    let s_train = student.forward(&data::batch(&[&s], &ad));
    let tf = Tensor::<2>::from_data(t_out.features[0].clone().into_data(), &ad);
    let w = Tensor::<1>::from_data(TensorData::new(vec![1f32; n1], [n1]), &ad);
    let loss = distill_loss(s_train.features[0].clone(), tf, w);
    let grads = GradientsParams::from_grads(loss.backward(), &student);
    assert!(!grads.is_empty());
    let mut opt = AdamConfig::new().init();
    let stepped = opt.step(1e-2, student.clone(), grads);
    assert_ne!(fingerprint(&stepped.valid()), before);
    assert_eq!(fingerprint(&teacher), before);
}

fn info_for(cfg: &PoseNetConfig, in_dim: usize) -> super::model::ModelInfo {
    super::model::ModelInfo {
        kind: super::model::KIND.into(),
        net: cfg.clone(),
        in_dim,
        objects: vec![5],
        dehaze: None,
        train: Default::default(),
        teacher: None,
        data: "test".into(),
        epochs_done: 0,
        history: Vec::new(),
        parameters: 0,
        precise_bn: false,
        init: None,
    }
}

/// The network's (inference) keypoint output on a fixed sample: a fingerprint of its
/// weights.
fn fingerprint(net: &PoseNet) -> Vec<f32> {
    let (s, _) = sample(9, false);
    let dev = Device::flex();
    net.forward(&data::batch(&[&s], &dev))
        .kp
        .into_data()
        .convert::<f32>()
        .try_into_vec()
        .unwrap()
}

#[test]
fn distill_weights_keep_the_top_fraction() {
    let a = [0.1f32, 0.9, 0.5, 0.0, 0.7];
    let w = distill_weights(&[&a], 5, 0.4);
    assert_eq!(w.iter().filter(|&&x| x > 0.0).count(), 2);
    assert!((w[1] - 0.901).abs() < 1e-6 && (w[4] - 0.701).abs() < 1e-6);
}

#[test]
fn seg_weights_mix_the_pixel_mean_and_the_class_mean() {
    // three background pixels and one object pixel
    let l = [0i64, 0, 0, 1];
    let close = |a: &[f32], b: &[f32]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-6);
    assert!(close(&seg_weights(&l, 0.0), &[0.25; 4]));
    // balanced: each class 1/2, spread over its pixels
    assert!(close(
        &seg_weights(&l, 1.0),
        &[1.0 / 6.0, 1.0 / 6.0, 1.0 / 6.0, 0.5]
    ));
    // half and half: 0.5·0.25 + 0.5·(1/6) and 0.5·0.25 + 0.5·0.5
    let h = seg_weights(&l, 0.5);
    assert!(close(
        &h,
        &[0.208_333_33, 0.208_333_33, 0.208_333_33, 0.375]
    ));
    assert!((h.iter().sum::<f32>() - 1.0).abs() < 1e-6);
}

#[test]
fn save_then_load_gives_identical_outputs() {
    let cfg = PoseNetConfig::tiny();
    let dev = Device::flex();
    dev.seed(5);
    let net = PoseNet::new(&cfg, 10, 2, &dev);
    let dir = tempfile::tempdir().unwrap();
    let info = info_for(&cfg, 10);
    super::model::save(dir.path(), &info, &net).unwrap();
    let (info2, net2) = super::model::load(dir.path(), &dev).unwrap();
    assert_eq!(info2, info);
    let (s, _) = sample(0, true);
    let a: Vec<f32> = net
        .forward(&data::batch(&[&s], &dev))
        .kp
        .into_data()
        .convert::<f32>()
        .try_into_vec()
        .unwrap();
    let b: Vec<f32> = net2
        .forward(&data::batch(&[&s], &dev))
        .kp
        .into_data()
        .convert::<f32>()
        .try_into_vec()
        .unwrap();
    assert_eq!(a, b);
    // a config whose widths differ from the weights is refused with the file named
    let mut bad = info.clone();
    bad.net.head_width = 16;
    std::fs::write(
        dir.path().join("config.json"),
        serde_json::to_string(&bad).unwrap(),
    )
    .unwrap();
    let e = super::model::load(dir.path(), &dev)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("model.safetensors") && e.contains("do not match"),
        "{e}"
    );
    // no config at all
    std::fs::remove_file(dir.path().join("config.json")).unwrap();
    let e = super::model::load(dir.path(), &dev)
        .unwrap_err()
        .to_string();
    assert!(e.contains("config.json"), "{e}");
}

#[test]
fn a_tiny_network_learns_a_fixed_batch() {
    use burn::optim::{AdamConfig, GradientsParams};
    let cfg = PoseNetConfig::tiny();
    let base = Device::flex();
    base.seed(7);
    let ad = base.clone().autodiff();
    let (s, t) = sample(0, true);
    let (s2, t2) = sample(1, true);
    assert!(s.labels.contains(&1) && s.labels.contains(&0));
    let mut net = PoseNet::new(&cfg, 10, 2, &ad);
    let mut opt = AdamConfig::new().init();
    let labels: Vec<u8> = s.labels.iter().chain(&s2.labels).copied().collect();
    let kp: Vec<f32> = t.kp.iter().chain(&t2.kp).copied().collect();
    let ctr: Vec<f32> = t.ctr.iter().chain(&t2.ctr).copied().collect();
    let mut losses = Vec::new();
    for _ in 0..40 {
        let out = net.forward(&data::batch(&[&s, &s2], &ad));
        let l = kp_losses(&out, &labels, &kp, &ctr, None, 2, cfg.points, &ad);
        let loss = l.seg * 2.0 + l.kp + l.ctr;
        losses.push(loss.clone().into_scalar::<f32>());
        let g = GradientsParams::from_grads(loss.backward(), &net);
        net = opt.step(5e-3, net, g);
    }
    let first = losses[0];
    let last = *losses.last().unwrap();
    assert!(last < 0.5 * first, "loss {first} → {last}");
}

#[test]
fn targets_point_from_each_object_point_to_its_keypoints() {
    let (s, t) = sample(0, false);
    let obj = objects();
    let i = s.labels.iter().position(|&l| l == 1).unwrap();
    // pose: identity rotation, t = 0.7 m along z
    for j in 0..8 {
        for d in 0..3 {
            let kp = obj.keypoints[0][j][d] + if d == 2 { 0.7 } else { 0.0 };
            let want = kp - f64::from(s.xyz[i][d]);
            assert!((f64::from(t.kp[i * 24 + 3 * j + d]) - want).abs() < 1e-6);
        }
    }
    let bg = s.labels.iter().position(|&l| l == 0).unwrap();
    assert!(t.kp[bg * 24..bg * 24 + 24].iter().all(|&x| x == 0.0));
}

/// [`frame`] with its object at a fixed pose (R, t in mm), and `points` pixels drawn
/// with a fixed seed.
fn posed_frame(
    points: usize,
) -> (
    View,
    Frame,
    Intrinsics,
    nalgebra::Matrix3<f64>,
    Vector3<f64>,
    Vec<usize>,
) {
    let (view, mut fr, k) = frame();
    let r = *nalgebra::Rotation3::from_euler_angles(0.4, -0.7, 1.9).matrix();
    let t = Vector3::new(12.0, -30.0, 690.0);
    fr.poses = vec![(1, Pose::new(r, t))];
    let mut rng = data::rng_for(2, 0, 0);
    let px = data::choose_pixels(&view.depth, None, points, &mut rng).unwrap();
    (view, fr, k, r, t, px)
}

#[test]
fn voting_on_exact_offsets_recovers_the_pose() {
    use super::infer::vote;
    use super::voting::MeanShiftConfig;
    let cfg = PoseNetConfig::tiny();
    let (view, fr, k, r, t, px) = posed_frame(cfg.points);
    let s = data::build_sample(&cfg, &view, &k, &px, &fr.labels, false, [0.0; 3]);
    let tg = data::targets(&s, &fr, &objects());
    let label: Vec<usize> = s.labels.iter().map(|&l| usize::from(l)).collect();
    let (dets, _, _) = vote(
        &s.xyz,
        &label,
        &tg.kp,
        &tg.ctr,
        None,
        None,
        &objects(),
        &MeanShiftConfig::default(),
        10,
        None,
        [0.0; 3],
    );
    assert_eq!(dets.len(), 1);
    let d = &dets[0];
    assert_eq!(d.obj_id, 5);
    // offsets are f32: the pose comes back to about a micrometre
    assert!((d.pose.r - r).abs().max() < 1e-4, "R {}", d.pose.r);
    assert!((d.pose.t - t).abs().max() < 1e-2, "t {}", d.pose.t);
    // no points of the object: no estimate
    let none = vec![0usize; label.len()];
    let (d0, _, _) = vote(
        &s.xyz,
        &none,
        &tg.kp,
        &tg.ctr,
        None,
        None,
        &objects(),
        &MeanShiftConfig::default(),
        10,
        None,
        [0.0; 3],
    );
    assert!(d0.is_empty());
    // positions relative to an origin (a crop's centre): the same pose comes back
    let o = [0.05f32, -0.03, 0.6];
    let so = data::build_sample(&cfg, &view, &k, &px, &fr.labels, false, o);
    assert!((so.xyz[0][2] - (s.xyz[0][2] - 0.6)).abs() < 1e-6);
    let tgo = data::targets(&so, &fr, &objects());
    let (dets, _, _) = vote(
        &so.xyz,
        &label,
        &tgo.kp,
        &tgo.ctr,
        None,
        None,
        &objects(),
        &MeanShiftConfig::default(),
        10,
        Some(1),
        o,
    );
    assert_eq!(dets.len(), 1);
    assert!(
        (dets[0].pose.t - t).abs().max() < 1e-2,
        "t {}",
        dets[0].pose.t
    );
    assert!((dets[0].centre[2] * 1000.0 - t.z).abs() < 30.0);
    // the ground-truth model-frame coordinates through the coordinate fit: the same pose
    let (dets, _, _) = vote(
        &so.xyz,
        &label,
        &tgo.kp,
        &tgo.ctr,
        Some(&tgo.coord),
        None,
        &objects(),
        &MeanShiftConfig::default(),
        10,
        Some(1),
        o,
    );
    assert_eq!(dets.len(), 1);
    assert!(
        (dets[0].pose.r - r).abs().max() < 1e-4,
        "R {}",
        dets[0].pose.r
    );
    assert!(
        (dets[0].pose.t - t).abs().max() < 1e-2,
        "t {}",
        dets[0].pose.t
    );
}

/// A crop network whose offset heads put the centre and keypoints at the crop's origin
/// (what the shipped ones learned) and whose coordinate head is right: the coordinate
/// fit's translation is the object's, 40 mm from the origin, not the origin's; the
/// keypoint fit's is the origin's.
#[test]
fn the_coordinate_fit_takes_its_translation_from_the_correspondences_not_the_origin() {
    use super::infer::vote;
    use super::voting::MeanShiftConfig;
    let cfg = PoseNetConfig::tiny();
    let (view, fr, k, r, t, px) = posed_frame(cfg.points);
    // the crop's origin 40 mm to the side of the object's centre
    let o = [
        (t.x / 1000.0 + 0.04) as f32,
        (t.y / 1000.0) as f32,
        (t.z / 1000.0) as f32,
    ];
    let s = data::build_sample(&cfg, &view, &k, &px, &fr.labels, false, o);
    let tg = data::targets(&s, &fr, &objects());
    let label: Vec<usize> = s.labels.iter().map(|&l| usize::from(l)).collect();
    let objs = objects();
    let n_kp = objs.keypoints[0].len();
    // offsets to the origin (the centre) and to the keypoints posed about it
    let mut ctr = vec![0f32; s.xyz.len() * 3];
    let mut kp = vec![0f32; s.xyz.len() * 3 * n_kp];
    for (i, q) in s.xyz.iter().enumerate() {
        for d in 0..3 {
            ctr[i * 3 + d] = -q[d];
        }
        for (j, m) in objs.keypoints[0].iter().enumerate() {
            let rm = r * Vector3::new(m[0], m[1], m[2]);
            for d in 0..3 {
                kp[(i * n_kp + j) * 3 + d] = rm[d] as f32 - q[d];
            }
        }
    }
    let fit = |coord: Option<&[f32]>| {
        let (d, _, _) = vote(
            &s.xyz,
            &label,
            &kp,
            &ctr,
            coord,
            None,
            &objs,
            &MeanShiftConfig::default(),
            10,
            Some(1),
            o,
        );
        assert_eq!(d.len(), 1);
        d[0].pose.t
    };
    let with_coords = fit(Some(&tg.coord));
    assert!((with_coords - t).abs().max() < 0.05, "t {with_coords}");
    let keypoints = fit(None);
    assert!(
        (keypoints.x - (t.x + 40.0)).abs() < 0.5,
        "the keypoint fit follows the origin: t {keypoints}"
    );
}

#[test]
fn a_widened_teacher_trains_as_a_student_and_starts_equal() {
    use burn::optim::{AdamConfig, GradientsParams};
    let cfg = PoseNetConfig::tiny();
    let base = Device::flex();
    base.seed(11);
    let ad = base.clone().autodiff();
    let teacher = PoseNet::new(&cfg, 9, 2, &ad);
    let (s9, _) = sample(0, false);
    let (s10, _) = sample(0, true);
    let want = teacher.valid().forward(&data::batch(&[&s9], &base)).kp;
    let student = teacher.widen_input(10);
    assert_eq!(student.in_dim(), 10);
    let got = student.valid().forward(&data::batch(&[&s10], &base)).kp;
    let (a, b): (Vec<f32>, Vec<f32>) = (
        want.into_data().convert::<f32>().try_into_vec().unwrap(),
        got.into_data().convert::<f32>().try_into_vec().unwrap(),
    );
    let diff = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (x - y).abs())
        .fold(0f32, f32::max);
    assert!(diff < 1e-5, "widened network differs by {diff}");
    // and it trains: a few Adam steps on one batch lower the loss
    let batch = data::batch(&[&s10], &ad);
    let loss = |n: &PoseNet| -> f32 {
        n.valid()
            .forward(&data::batch(&[&s10], &base))
            .kp
            .abs()
            .mean()
            .into_scalar::<f32>()
    };
    let before = loss(&student);
    let mut opt = AdamConfig::new().init();
    let mut student = student;
    for _ in 0..5 {
        let out = student.forward(&batch);
        let g = GradientsParams::from_grads(out.kp.abs().mean().backward(), &student);
        student = opt.step(1e-2, student, g);
    }
    let after = loss(&student);
    assert!(after < 0.9 * before, "loss {before} → {after}");
}

/// The dense network (`dense`): the organised crop as a 7-channel image (8 with
/// attention), per-point outputs read at each point's pixel, distillation features of
/// every level's points, no index pyramid; a widened teacher computes what it did.
#[test]
fn the_dense_network_reads_points_at_their_pixels_and_widens_exactly() {
    let cfg = PoseNetConfig {
        dense: true,
        coord_head: true,
        ..PoseNetConfig::tiny()
    };
    let (view, fr, k) = frame();
    let mut rng = data::rng_for(0, 0, 0);
    let px = data::choose_pixels(&view.depth, None, cfg.points, &mut rng).unwrap();
    let s9 = data::build_sample(&cfg, &view, &k, &px, &fr.labels, false, [0.0; 3]);
    let s10 = data::build_sample(&cfg, &view, &k, &px, &fr.labels, true, [0.0; 3]);
    assert!(s9.pyramid.is_empty());
    let area = s9.size.area();
    assert_eq!(s9.image.len(), 7 * area);
    assert_eq!(s10.image.len(), 8 * area);
    // channel 6 flags depth, channels 3–5 hold the position × 10 where it is set
    let valid = (0..area).filter(|&j| s9.image[6 * area + j] == 1.0).count();
    assert!(valid > 0 && valid <= area);
    let dev = Device::flex();
    dev.seed(3);
    let teacher = PoseNet::new(&cfg, 9, 3, &dev);
    let out = teacher.forward(&data::batch(&[&s9, &s9], &dev));
    let sizes = cfg.level_sizes();
    assert_eq!(out.kp.dims(), [2 * cfg.points, 24]);
    assert_eq!(
        out.coord.as_ref().map(|c| c.dims()),
        Some([2 * cfg.points, 3])
    );
    for (l, f) in out.features.iter().enumerate() {
        assert_eq!(f.dims()[0], 2 * sizes[l + 1], "level {}", l + 1);
    }
    // both samples are the same frame: the same outputs
    let kp: Vec<f32> = out.kp.into_data().convert::<f32>().try_into_vec().unwrap();
    let half = kp.len() / 2;
    assert!(kp[..half]
        .iter()
        .zip(&kp[half..])
        .all(|(a, b)| (a - b).abs() < 1e-5));
    let want = teacher.forward(&data::batch(&[&s9], &dev)).kp;
    let student = teacher.widen_input(10);
    let got = student.forward(&data::batch(&[&s10], &dev)).kp;
    let (a, b): (Vec<f32>, Vec<f32>) = (
        want.into_data().convert::<f32>().try_into_vec().unwrap(),
        got.into_data().convert::<f32>().try_into_vec().unwrap(),
    );
    let diff = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (x - y).abs())
        .fold(0f32, f32::max);
    assert!(diff < 1e-5, "widened dense network differs by {diff}");
}

#[test]
fn preset_parameter_counts() {
    let dev = Device::flex();
    let cpu = PoseNet::new(&PoseNetConfig::cpu(), 10, 5, &dev).num_params();
    let paper = PoseNet::new(&PoseNetConfig::paper(), 10, 5, &dev).num_params();
    eprintln!("parameters: cpu {cpu}, paper {paper}");
    // what the presets' docs say: the paper preset 35.7 M (FFB6D: 33.8 M), the cpu one
    // under 1 M (10 point channels, 4 objects + background)
    assert_eq!((paper as f64 / 1e5).round() / 10.0, 35.7, "paper: {paper}");
    assert!(cpu < 1_000_000, "cpu: {cpu}");
}

/// The geometry's share of the accuracy: ground-truth segmentation and offsets with
/// Gaussian noise of σ = 1 cm per coordinate, through the voting and the fit, on the
/// four built-in objects, 200 points of the camera-facing surface each (what a crop the
/// object fills at 40 % of 512 points gives), random poses at 0.45–1 m.
#[test]
fn ground_truth_labels_and_noisy_offsets_vote_to_99_percent() {
    use super::infer::vote;
    use super::voting::MeanShiftConfig;
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let normal = |rng: &mut rand_chacha::ChaCha8Rng| {
        let u1: f64 = rng.random_range(f64::MIN_POSITIVE..1.0);
        let u2: f64 = rng.random();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    };
    let (mut correct, mut total) = (0usize, 0usize);
    for name in ["cat", "glue", "ballvalve", "globevalve"] {
        let a = crate::synth::builtin_asset(name).unwrap();
        let kps = a.mesh.farthest_point_keypoints(8);
        let c = a.mesh.aabb().unwrap().center();
        let m = |p: &nalgebra::Point3<f64>| [p.x / 1000.0, p.y / 1000.0, p.z / 1000.0];
        let objs = ObjectSet {
            ids: vec![a.obj_id],
            keypoints: vec![kps.iter().map(m).collect()],
            centres: vec![m(&c)],
            diameters: vec![a.mesh.diameter() / 1000.0],
            fragments: Vec::new(),
            surfaces: Vec::new(),
        };
        let points = crate::metrics::ModelPoints::new(a.mesh.vertices.clone());
        let metric = if a.symmetric {
            crate::metrics::Metric::Adds
        } else {
            crate::metrics::Metric::Add
        };
        let normals = a.mesh.normals.as_ref().unwrap();
        for _ in 0..40 {
            let axis = Vector3::new(normal(&mut rng), normal(&mut rng), normal(&mut rng));
            let r =
                *nalgebra::Rotation3::new(axis.normalize() * rng.random_range(0.0..3.1)).matrix();
            let t = Vector3::new(
                rng.random_range(-100.0..100.0),
                rng.random_range(-100.0..100.0),
                rng.random_range(450.0..1000.0),
            );
            let gt = Pose::new(r, t);
            let facing: Vec<usize> = (0..a.mesh.vertices.len())
                .filter(|&i| {
                    let p = gt.transform(&a.mesh.vertices[i]);
                    let n = r * normals[i].cast::<f64>();
                    n.dot(&p.coords) < 0.0
                })
                .collect();
            let chosen: Vec<usize> = (0..200)
                .map(|_| facing[rng.random_range(0..facing.len())])
                .collect();
            let mut xyz = Vec::new();
            let (mut kp, mut ctr) = (Vec::new(), Vec::new());
            for &i in &chosen {
                let p = gt.transform(&a.mesh.vertices[i]).coords / 1000.0;
                xyz.push([p.x as f32, p.y as f32, p.z as f32]);
                for target in kps.iter().map(|k| gt.transform(k).coords / 1000.0) {
                    for d in 0..3 {
                        kp.push((target[d] - p[d] + 0.01 * normal(&mut rng)) as f32);
                    }
                }
                let cc = gt.transform(&c).coords / 1000.0;
                for d in 0..3 {
                    ctr.push((cc[d] - p[d] + 0.01 * normal(&mut rng)) as f32);
                }
            }
            let label = vec![1usize; xyz.len()];
            let (dets, _, _) = vote(
                &xyz,
                &label,
                &kp,
                &ctr,
                None,
                None,
                &objs,
                &MeanShiftConfig::default(),
                10,
                None,
                [0.0; 3],
            );
            total += 1;
            if let Some(d) = dets.first() {
                let err = points.error(metric, &d.pose, &gt);
                correct += usize::from(err < 0.1 * a.mesh.diameter());
            }
        }
    }
    let acc = correct as f64 / total as f64;
    eprintln!("GT labels, σ = 1 cm offsets: {correct}/{total} correct");
    assert!(acc >= 0.99, "accuracy {acc} ({correct}/{total})");
}

/// Adam's moments survive a checkpoint: 3 steps straight equal 1 step, a save of the
/// weights (burnpack, which keeps parameter ids) and of the optimiser, a load into a new
/// network and optimiser, then 2 steps.
#[test]
fn optimizer_state_round_trips_through_a_checkpoint() {
    use burn::optim::{AdamConfig, GradientsParams};
    let cfg = PoseNetConfig::tiny();
    let (s, t) = sample(0, true);
    let step = |net: PoseNet, opt: &mut burn::optim::ModuleOptimizer, ad: &Device| {
        let out = net.forward(&data::batch(&[&s], ad));
        let l = kp_losses(&out, &s.labels, &t.kp, &t.ctr, None, 1, cfg.points, ad);
        let loss = l.seg * 2.0 + l.kp + l.ctr;
        let g = GradientsParams::from_grads(loss.backward(), &net);
        opt.step(5e-3, net, g)
    };
    // split: checkpoint after step 1; fresh: then forget the moments (the control)
    // one initial record for every run: the parameters initialise lazily from Flex's
    // global random generator, which the tests beside this one draw from too, so seeding
    // it before each run does not give each run the same weights
    let base = Device::flex();
    base.seed(11);
    let ad = base.clone().autodiff();
    let init = PoseNet::new(&cfg, 10, 2, &ad).into_record();
    let run = |split: bool, fresh_moments: bool| -> Vec<f32> {
        let mut net = PoseNet::new(&cfg, 10, 2, &ad).load_record(init.clone());
        let mut opt = AdamConfig::new().init();
        net = step(net, &mut opt, &ad);
        if split {
            let dir = tempfile::tempdir().unwrap();
            super::train::save_optimizer_state(dir.path(), 1, &net, &opt).unwrap();
            let fresh = PoseNet::new(&cfg, 10, 2, &ad);
            let (n2, o2) = super::train::load_optimizer_state(dir.path(), 1, fresh).unwrap();
            net = n2;
            opt = if fresh_moments {
                AdamConfig::new().init()
            } else {
                o2
            };
        }
        net = step(net, &mut opt, &ad);
        net = step(net, &mut opt, &ad);
        let out = net.valid().forward(&data::batch(&[&s], &base));
        out.kp
            .into_data()
            .convert::<f32>()
            .try_into_vec::<f32>()
            .unwrap()
    };
    let worst = |a: &[f32], b: &[f32]| {
        assert_eq!(a.len(), b.len());
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f32::max)
    };
    // and one thread: rayon's adaptive splitting (Flex's matmuls and reductions) may
    // change the order of float sums with the machine's load, and Adam's normalised steps
    // amplify a last-bit difference of a near-zero gradient
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let run = |split: bool, fresh_moments: bool| pool.install(|| run(split, fresh_moments));
    let straight = run(false, false);
    let resumed = run(true, false);
    assert!(
        worst(&straight, &resumed) == 0.0,
        "largest difference {}",
        worst(&straight, &resumed)
    );
    // without the moments the run goes elsewhere: the comparison above can fail
    assert!(worst(&straight, &run(true, true)) > 1e-6);
}

#[test]
fn dense_heads_train_and_exact_pixel_offsets_vote_the_centre() {
    use burn::optim::{AdamConfig, GradientsParams};
    let mut cfg = PoseNetConfig::tiny();
    cfg.pixel_heads = true;
    let (view, fr, k) = frame();
    let mut rng = data::rng_for(3, 0, 0);
    let px = data::choose_pixels(&view.depth, None, cfg.points, &mut rng).unwrap();
    let s = data::build_sample(&cfg, &view, &k, &px, &fr.labels, false, [0.0; 3]);
    let t = data::targets(&s, &fr, &objects());
    // one label and position per network pixel (20×15 at 1/8), the box's pixels labelled
    assert_eq!(s.pix_labels.len(), 20 * 15);
    let on: Vec<usize> = (0..s.pix_labels.len())
        .filter(|&i| s.pix_labels[i] == 1)
        .collect();
    assert_eq!(on.len(), 5 * 5);
    // exact offsets and one-hot logits: the votes meet at the GT centre (0, 0, 0.7 m)
    let seg: Vec<f32> = s
        .pix_labels
        .iter()
        .flat_map(|&l| if l == 1 { [0.0, 5.0] } else { [5.0, 0.0] })
        .collect();
    let found = super::infer::pixel_centres(
        &s,
        &seg,
        &t.pix_ctr,
        2,
        &super::voting::MeanShiftConfig::default(),
        10,
        1,
        &[],
    );
    let (c, score) = found[0][0];
    assert!((c - Vector3::new(0.0, 0.0, 0.7)).norm() < 1e-4, "{c}");
    assert!(score > 0.0 && score < 1.0);
    // two places: 15 of the box's pixels vote for the GT centre, 10 for a point 0.3 m
    // to its side; asked for 2 candidates at least 0.1 m apart, both, the larger first
    let ms = super::voting::MeanShiftConfig::default();
    let mut ctr2 = t.pix_ctr.clone();
    for &i in &on[15..] {
        ctr2[i * 3] += 0.3;
    }
    let two = super::infer::pixel_centres(&s, &seg, &ctr2, 2, &ms, 10, 2, &[0.1]);
    assert_eq!(two[0].len(), 2, "{two:?}");
    assert!((two[0][0].0 - Vector3::new(0.0, 0.0, 0.7)).norm() < 1e-4);
    assert!((two[0][1].0 - Vector3::new(0.3, 0.0, 0.7)).norm() < 1e-4);
    assert!(
        (two[0][0].1 / two[0][1].1 - 1.5).abs() < 1e-9,
        "15 against 10 votes"
    );
    // one asked for, or the other place within the exclusion radius: the larger alone
    for (modes, radius) in [(1, 0.1), (2, 0.5)] {
        let one = super::infer::pixel_centres(&s, &seg, &ctr2, 2, &ms, 10, modes, &[radius]);
        assert_eq!(one[0].len(), 1, "{modes} {radius}: {one:?}");
    }
    // the dense heads have their shapes and their losses fall on a fixed batch
    let base = Device::flex();
    base.seed(5);
    let ad = base.clone().autodiff();
    let mut net = PoseNet::new(&cfg, 9, 2, &ad);
    let mut opt = AdamConfig::new().init();
    let mut first = 0.0;
    let mut last = 0.0;
    for step in 0..30 {
        let out = net.forward(&data::batch(&[&s], &ad));
        let (ps, pc) = out.pixels.clone().unwrap();
        assert_eq!(ps.dims(), [300, 2]);
        assert_eq!(pc.dims(), [300, 3]);
        let (a, b) = super::train::pixel_losses(ps, pc, &[&s], &[&t], 0.0, &ad);
        let loss = a * 2.0 + b;
        let v = loss.clone().into_scalar::<f32>();
        if step == 0 {
            first = v;
        }
        last = v;
        let g = GradientsParams::from_grads(loss.backward(), &net);
        net = opt.step(5e-3, net, g);
    }
    assert!(last < 0.5 * first, "dense loss {first} → {last}");
}

/// `head_scale` multiplies the offset and coordinate heads' outputs (the weights the
/// same), and a config written before it reads as 1.
#[test]
fn head_scale_multiplies_the_offset_heads_and_defaults_to_one() {
    let dev = Device::flex();
    dev.seed(7);
    let cfg = PoseNetConfig {
        coord_head: true,
        ..PoseNetConfig::tiny()
    };
    let net = PoseNet::new(&cfg, 9, 2, &dev);
    let scaled = PoseNet::new(
        &PoseNetConfig {
            head_scale: 0.1,
            ..cfg.clone()
        },
        9,
        2,
        &dev,
    )
    .load_record(net.clone().into_record());
    let (s, _) = sample(3, false);
    let v = |t: Tensor<2>| -> Vec<f32> { t.into_data().convert::<f32>().try_into_vec().unwrap() };
    let (a, b) = (
        net.forward(&data::batch(&[&s], &dev)),
        scaled.forward(&data::batch(&[&s], &dev)),
    );
    assert_eq!(v(a.seg), v(b.seg), "segmentation is not scaled");
    for (x, y) in [
        (v(a.kp), v(b.kp)),
        (v(a.ctr), v(b.ctr)),
        (v(a.coord.unwrap()), v(b.coord.unwrap())),
    ] {
        assert_eq!(x.len(), y.len());
        for (p, q) in x.iter().zip(&y) {
            assert!(
                (p * 0.1 - q).abs() <= 1e-6 * p.abs().max(1.0),
                "{p} × 0.1 ≠ {q}"
            );
        }
    }
    let mut old = serde_json::to_value(&cfg).unwrap();
    old.as_object_mut().unwrap().remove("head_scale");
    let back: PoseNetConfig = serde_json::from_value(old).unwrap();
    assert_eq!(back.head_scale, 1.0);
    assert_eq!(PoseNetConfig::cpu().head_scale, 0.1);
}

/// Fragment labels, the fragment loss and the snapping of coordinates, against values
/// computed by hand on two fragments 0.1 m apart.
#[test]
fn fragment_labels_loss_and_snapping_match_hand_computed_values() {
    use super::infer::snap_to_fragments;
    use super::train::fragment_loss;
    let mut objs = objects();
    objs.fragments = vec![vec![[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]]];
    assert_eq!(objs.fragment_of(1, [0.02, 0.01, 0.0]), 0);
    assert_eq!(objs.fragment_of(1, [0.07, 0.0, 0.0]), 1);
    // a background row (ignored), an object point on fragment 0 and one on fragment 1,
    // both with logits (0, ln 3): p = (1/4, 3/4); cross-entropy ln 4 and ln 4/3
    let dev = Device::flex();
    let l3 = 3f32.ln();
    let logits = Tensor::<2>::from_data(
        TensorData::new(vec![5.0, 0.0, 0.0, l3, 0.0, l3], [3, 2]),
        &dev,
    );
    let coord = [0.5f32, 0.5, 0.5, 0.01, 0.0, 0.0, 0.09, 0.0, 0.0];
    let v = fragment_loss(logits, &[0, 1, 1], &coord, &objs, &dev).into_scalar::<f32>();
    let want = (4f32.ln() + (4f32 / 3.0).ln()) / 2.0;
    assert!((v - want).abs() < 1e-5, "{v} against {want}");
    // snapping: spacing 0.1 m, so a prediction stays within 0.05 m of its fragment;
    // point 0 (fragment 1) is 0.2 m off along y and is cut to 0.05, point 1 (fragment 0)
    // is 0.01 m from it and stays
    let mut c = vec![0.1f32, 0.2, 0.0, 0.01, 0.0, 0.0];
    snap_to_fragments(&mut c, &[0.0, 1.0, 1.0, 0.0], &objs, 1);
    let want = [0.1f32, 0.05, 0.0, 0.01, 0.0, 0.0];
    assert!(
        c.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-6),
        "{c:?}"
    );
}

/// A network with a fragment head loads the weights of one without it only when told
/// that the head is new; the weights it shares then equal the file's.
#[test]
fn weights_load_into_a_network_with_a_new_head_only_when_it_is_named() {
    let mut cfg = PoseNetConfig::tiny();
    cfg.coord_head = true;
    let dev = Device::flex();
    dev.seed(3);
    let net = PoseNet::new(&cfg, 9, 2, &dev);
    let dir = tempfile::tempdir().unwrap();
    super::model::save(dir.path(), &info_for(&cfg, 9), &net).unwrap();
    let mut with = cfg.clone();
    with.fragments = 8;
    let e = super::model::load_weights(dir.path(), PoseNet::new(&with, 9, 2, &dev), &[])
        .unwrap_err()
        .to_string();
    assert!(e.contains("missing") && e.contains("frag"), "{e}");
    let loaded =
        super::model::load_weights(dir.path(), PoseNet::new(&with, 9, 2, &dev), &["frag"]).unwrap();
    assert_eq!(fingerprint(&loaded), fingerprint(&net));
    let (s, _) = sample(9, false);
    let out = loaded.forward(&data::batch(&[&s], &dev));
    assert_eq!(out.frag.unwrap().dims(), [cfg.points, 8]);
}

/// The fragment fit: when 60 % of the coordinate head's model positions are those of
/// the view a half-turn about the model z axis away (what a regression of a
/// near-symmetric object gives) but the fragment head names each point's true
/// fragment, the coordinate fit alone takes the wrong view and the fragment fit (RANSAC
/// of the positions kept in their fragments' cells, the hypothesis the fragment head
/// finds most likely) the right one, to within 1°.
#[test]
fn the_fragment_fit_takes_the_view_the_fragments_name() {
    use super::infer::vote;
    use super::voting::MeanShiftConfig;
    let mut cfg = PoseNetConfig::tiny();
    cfg.points = 2048;
    let (view, fr, k, r, _, px) = posed_frame(cfg.points);
    let o = [0.0f32, 0.0, 0.7];
    let s = data::build_sample(&cfg, &view, &k, &px, &fr.labels, false, o);
    let tg = data::targets(&s, &fr, &objects());
    let label: Vec<usize> = s.labels.iter().map(|&l| usize::from(l)).collect();
    let on: Vec<usize> = (0..label.len()).filter(|&i| label[i] == 1).collect();
    assert!(on.len() > 60, "{} object points", on.len());
    // 16 fragment centres: the true positions of every few object points
    let mut objs = objects();
    let at = |i: usize| [0, 1, 2].map(|d| f64::from(tg.coord[i * 3 + d]));
    objs.fragments = vec![on
        .iter()
        .step_by(on.len() / 16)
        .take(16)
        .map(|&i| at(i))
        .collect()];
    let nf = objs.fragments[0].len();
    let mut logp = vec![(0.15f32 / (nf - 1) as f32).ln(); label.len() * nf];
    let mut coord = tg.coord.clone();
    for (j, &i) in on.iter().enumerate() {
        let f = objs.fragment_of(1, at(i));
        logp[i * nf + f] = 0.85f32.ln();
        if j % 5 < 3 {
            coord[i * 3] = -coord[i * 3];
            coord[i * 3 + 1] = -coord[i * 3 + 1];
        }
    }
    let fit = |frag: Option<&[f32]>| {
        let (d, _, _) = vote(
            &s.xyz,
            &label,
            &tg.kp,
            &tg.ctr,
            Some(&coord),
            frag,
            &objs,
            &MeanShiftConfig::default(),
            10,
            Some(1),
            o,
        );
        assert_eq!(d.len(), 1);
        let c = ((d[0].pose.r.transpose() * r).trace() - 1.0) / 2.0;
        c.clamp(-1.0, 1.0).acos().to_degrees()
    };
    let wrong = fit(None);
    assert!(wrong > 90.0, "the coordinate fit: {wrong}°");
    let right = fit(Some(&logp));
    assert!(right < 1.0, "the fragment fit: {right}°");
}

#[test]
fn the_medoid_of_several_estimates_is_the_one_nearest_the_others() {
    use super::infer::{medoid, Detection};
    let at = |x: f64, yaw: f64| Detection {
        obj_id: 1,
        pose: Pose::new(
            *nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), yaw).matrix(),
            Vector3::new(x, 0.0, 500.0),
        ),
        score: 0.5,
        centre: [0.0; 3],
    };
    // the model origin alone: summed distances 110, 100 and 190 mm
    let origin = [[0.0; 3]];
    let a = [at(0.0, 0.0), at(10.0, 0.0), at(100.0, 0.0)];
    assert_eq!(medoid(&a, &origin).unwrap().pose.t.x, 10.0);
    // a point 0.1 m out on the model's x axis tells rotations apart: the half-turned
    // estimate puts it 200 mm from the other two, which lie 10 mm apart
    let pts = [[0.1, 0.0, 0.0]];
    let b = [at(0.0, std::f64::consts::PI), at(0.0, 0.0), at(10.0, 0.0)];
    let m = medoid(&b, &pts).unwrap();
    assert!(m.pose.r[(0, 0)] > 0.0, "{:?}", m.pose);
    assert!(medoid(&[], &pts).is_none());
    assert_eq!(medoid(&a[2..], &pts).unwrap().pose.t.x, 100.0);
}

#[test]
fn farthest_point_order_spreads_every_prefix_and_keeps_the_pixels() {
    // pixels u = 0, 1, 2, 3, 9 on row 0 and (u, v) = (0, 4) of a 10-wide grid. From the
    // first: (0, 4) and u = 9 are the farthest (squared 16 and 81) → 9; then the minimum
    // squared distances to {0, 9} are 1, 4, 9 for u = 1, 2, 3 and 16 for (0, 4) → (0, 4);
    // then u = 3 (min(9, 36, 25) = 9); then u = 1 and u = 2 tie at 1 → the earlier, 1.
    let mut px = vec![0usize, 1, 2, 3, 9, 40];
    data::fps_order(&mut px, 10, 6);
    assert_eq!(px, vec![0, 9, 40, 3, 1, 2]);
    // a wrap-padded draw: the repeats go last, the first pixel stays first
    let mut px = vec![5usize, 0, 9, 5, 0];
    data::fps_order(&mut px, 10, 5);
    assert_eq!(px[0], 5);
    let mut head = px[..3].to_vec();
    head.sort();
    assert_eq!(head, vec![0, 5, 9]);
    let mut all = px.clone();
    all.sort();
    assert_eq!(all, vec![0, 0, 5, 5, 9]);
    // the network's draw reorders only when its config asks
    let (view, _, _) = frame();
    let mut cfg = PoseNetConfig::tiny();
    let draw = |cfg: &PoseNetConfig| {
        use rand::SeedableRng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        data::choose_cloud(cfg, &view.depth, None, &mut rng).unwrap()
    };
    let plain = draw(&cfg);
    cfg.fps_pool = 1;
    let fps = draw(&cfg);
    assert_eq!(plain[0], fps[0]);
    assert_ne!(plain, fps);
    let (mut a, mut b) = (plain.clone(), fps.clone());
    a.sort();
    b.sort();
    assert_eq!(a, b);
    // a pool of 4·N: N distinct pixels, and the first 16 (a deep level) spread wider
    // than the plain draw's first 16
    cfg.fps_pool = 4;
    let pooled = draw(&cfg);
    assert_eq!(pooled.len(), cfg.points);
    let mut d = pooled.clone();
    d.sort();
    d.dedup();
    assert_eq!(d.len(), cfg.points);
    let w = view.depth.size().width;
    let min_gap = |px: &[usize]| {
        let mut m = f64::INFINITY;
        for (i, &p) in px.iter().enumerate() {
            for &q in &px[..i] {
                let du = (p % w) as f64 - (q % w) as f64;
                let dv = (p / w) as f64 - (q / w) as f64;
                m = m.min(du.hypot(dv));
            }
        }
        m
    };
    assert!(min_gap(&pooled[..16]) > min_gap(&plain[..16]));
}

/// A box 100 × 60 × 40 mm (centred on the origin) sampled on its faces every mm, red
/// where x > 20 mm and y > 0 (which no half-turn keeps) and grey elsewhere; with
/// `bump`, a 40 mm cube more on its +x +y corner (which breaks every half-turn).
fn two_tone_box(bump: bool) -> crate::geometry::Mesh {
    let mut vertices = Vec::new();
    let mut face = |half: [f64; 3], off: [f64; 3]| {
        for axis in 0..3 {
            for sign in [-1.0, 1.0] {
                let (a, b) = ((axis + 1) % 3, (axis + 2) % 3);
                let (na, nb) = ((2.0 * half[a]) as i64, (2.0 * half[b]) as i64);
                for i in 0..=na {
                    for j in 0..=nb {
                        let mut p = [0.0; 3];
                        p[axis] = sign * half[axis];
                        p[a] = -half[a] + i as f64;
                        p[b] = -half[b] + j as f64;
                        vertices.push(nalgebra::Point3::new(
                            p[0] + off[0],
                            p[1] + off[1],
                            p[2] + off[2],
                        ));
                    }
                }
            }
        }
    };
    face([50.0, 30.0, 20.0], [0.0; 3]);
    if bump {
        face([20.0, 20.0, 20.0], [40.0, 30.0, 0.0]);
    }
    let colors = vertices
        .iter()
        .map(|p| {
            if p.x > 20.0 && p.y > 0.0 {
                [200, 30, 30]
            } else {
                [90, 90, 90]
            }
        })
        .collect();
    crate::geometry::Mesh {
        vertices,
        faces: Vec::new(),
        colors: Some(colors),
        normals: None,
    }
}

#[test]
fn a_shape_is_alike_under_the_half_turns_that_map_it_onto_itself() {
    let d = 0.123;
    let plain = data::ColouredSurface::of_mesh(&two_tone_box(false), d).unwrap();
    // a box maps onto itself under each half-turn about its axes
    assert_eq!(plain.alike_turns().len(), 3);
    let bumped = data::ColouredSurface::of_mesh(&two_tone_box(true), d).unwrap();
    assert!(bumped.alike_turns().is_empty());
}

#[test]
fn the_colour_check_turns_an_estimate_half_round_where_only_colour_tells() {
    use super::crop::Window;
    let mesh = two_tone_box(false);
    let diam = 0.123;
    let surf = data::ColouredSurface::of_mesh(&mesh, diam).unwrap();
    let k = Intrinsics::new(500.0, 500.0, 80.0, 80.0);
    let truth = Pose::new(
        nalgebra::Rotation3::from_euler_angles(0.5, 0.35, 0.2).into_inner(),
        Vector3::new(0.0, 0.0, 500.0),
    );
    // the frame: the box's vertices splatted with a z-buffer (mm), under a haze-like
    // change of colour (gain 0.5, offset 100) that the check must not mind
    let size = ImageSize::new(160, 160);
    let mut depth = Image::<u16, 1>::new(size);
    let mut rgb = RgbImage::new(size);
    let cols = mesh.colors.as_ref().unwrap();
    for (v, c) in mesh.vertices.iter().zip(cols) {
        let p = truth.r * v.coords + truth.t;
        let (u, w) = (500.0 * p.x / p.z + 80.0, 500.0 * p.y / p.z + 80.0);
        let (u, w) = (u.round() as i64, w.round() as i64);
        if !(0..160).contains(&u) || !(0..160).contains(&w) {
            continue;
        }
        let (u, w) = (u as usize, w as usize);
        let z = p.z.round() as u16;
        if depth.get(u, w) == 0 || z < depth.get(u, w) {
            depth.set(u, w, z);
            let px = rgb.pixel_mut(u, w);
            for i in 0..3 {
                px[i] = (0.5 * f64::from(c[i]) + 100.0) as u8;
            }
        }
    }
    let depth = DepthMap::new(depth, 1.0);
    let win = Window {
        u0: 0,
        v0: 0,
        side: 160,
    };
    let centre = truth.t / 1000.0;
    let turned =
        |h: [f64; 3]| Pose::new(truth.r * Matrix3::from_diagonal(&Vector3::from(h)), truth.t);
    for wrong in [[-1.0, -1.0, 1.0], [1.0, -1.0, -1.0], [-1.0, 1.0, -1.0]] {
        let est = turned(wrong);
        let r = super::infer::colour_turn(&surf, &est, &centre, diam, &depth, &rgb, &k, &win);
        assert!((r - truth.r).norm() < 1e-9, "from the turn {wrong:?}: {r}");
    }
    let r = super::infer::colour_turn(&surf, &truth, &centre, diam, &depth, &rgb, &k, &win);
    assert!((r - truth.r).norm() < 1e-9, "the right pose moved: {r}");
}

#[test]
fn filled_points_carry_attention_one() {
    let (mut s, _) = sample(0, true);
    let (mut plain, _) = sample(0, false);
    // mark every other drawn pixel as filled
    let area = s.pixels.iter().max().unwrap() + 1;
    let mut filled = vec![false; area];
    for p in s.pixels.iter().step_by(2) {
        filled[*p] = true;
    }
    data::mark_filled(&mut s, &filled, true);
    data::mark_filled(&mut plain, &filled, false);
    for (i, p) in s.pixels.iter().enumerate() {
        let want = if filled[*p] { 1.0 } else { 0.5 };
        assert_eq!(s.attention[i], want);
        assert_eq!(s.feats[i * 10 + 9], want);
        // a 9-D cloud keeps its features: only the attention record changes
        assert_eq!(plain.feats.len(), s.feats.len() / 10 * 9);
        assert_eq!(plain.feats[i * 9..i * 9 + 9], s.feats[i * 10..i * 10 + 9]);
    }
}
