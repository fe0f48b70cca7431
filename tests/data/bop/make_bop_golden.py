#!/usr/bin/env python3
"""Golden values of BOP's VSD, MSSD, MSPD and average recalls, made by bop_toolkit's own
functions, for tests/suite/bop.rs.

Three steps (run from the repository root):

  1. python3 tests/data/bop/make_bop_golden.py scenario
       writes tests/data/bop/scenario.json: three objects (a box with a discrete
       symmetry whose axis is off the origin, a 12-gon prism with a continuous symmetry
       and a discrete flip, an asymmetric wedge), a camera, four test images with GT
       instances (visib_fract), BOP's targets, occluders, and estimates (several per
       instance, ties in score, one far off, one turned by the prism's symmetry, one of a
       non-target object).
  2. cargo test --release --test tests bop::write_depth_fixture -- --ignored
       ra6d renders, with its z-buffer rasteriser, the test depth of every image (all
       GT instances, a background plane and the occluders, quantised to 16 bits at
       depth_scale 0.1, stored as runs of raw values) and the depth of every object at
       every GT and estimated pose (its non-zero pixels):
       tests/data/bop/depths.json.
  3. BOP_TOOLKIT=/path/to/bop_toolkit python3 tests/data/bop/make_bop_golden.py golden
       runs bop_toolkit (commit cea62d651c7e395b2e1962b9749e4e89693c6ac4): the symmetry
       transformations (misc.get_symmetry_transformations, max_sym_disc_step 0.01),
       pose_error.vsd / mssd / mspd, misc.overlapping_sphere_projections, and the
       scoring of scripts/eval_calc_errors.py + eval_calc_scores.py (their per-image
       loops are copied below, as those scripts need BOP's dataset layout), i.e.
       pose_matching.match_poses_scene and score.calc_localization_scores at every BOP19
       threshold, and the averages of scripts/eval_bop19_pose.py. Writes golden.json.

bop_toolkit's renderers need OpenGL, which the machine that made the fixture lacks:
pose_error.vsd gets a stand-in renderer that returns the depth maps ra6d rendered in
step 2. The golden VSD values therefore check VSD's logic (distance images, BOP19
visibility masks, the step cost, sphere-overlap shortcut, matching) exactly, not the
rendering; ra6d's rasteriser is checked on hand-computed cases in src/metrics/vsd.rs.
Needs numpy and scipy (numpy 2.4.6, scipy 1.17.1 made the shipped file).
"""

import json
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
W, H = 128, 96
K = [200.0, 0.0, 63.7, 0.0, 200.0, 47.2, 0.0, 0.0, 1.0]
DEPTH_SCALE = 0.1


def box_mesh():
    # a box centred at (5, 0, 0): its half turn about z maps x to 10 − x
    v = []
    for i in range(8):
        v.append([5.0 + (20.0 if i & 1 else -20.0), 15.0 if i & 2 else -15.0, 10.0 if i & 4 else -10.0])
    f = [[0, 1, 3], [0, 3, 2], [4, 5, 7], [4, 7, 6], [0, 1, 5], [0, 5, 4],
         [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 3, 7], [1, 7, 5]]
    return v, f


def prism_mesh(n=12, r=15.0, h=15.0):
    v = []
    for z in (-h, h):
        for i in range(n):
            a = 2.0 * np.pi * i / n
            v.append([r * float(np.cos(a)), r * float(np.sin(a)), z])
    v.append([0.0, 0.0, -h])
    v.append([0.0, 0.0, h])
    f = []
    for i in range(n):
        j = (i + 1) % n
        f.append([i, j, n + j])
        f.append([i, n + j, n + i])
        f.append([2 * n, j, i])
        f.append([2 * n + 1, n + i, n + j])
    return v, f


def wedge_mesh():
    v = [[-20.0, -12.0, -8.0], [22.0, -10.0, -6.0], [-15.0, 14.0, -9.0], [-5.0, -4.0, 12.0], [8.0, 9.0, 4.0]]
    f = [[0, 1, 2], [0, 1, 3], [1, 2, 4], [0, 2, 3], [1, 3, 4], [2, 3, 4]]
    return v, f


def diameter(v):
    p = np.array(v)
    return float(max(np.linalg.norm(p[i] - p[j]) for i in range(len(p)) for j in range(len(p))))


def rot(angle, axis):
    a = np.array(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    c, s = np.cos(angle), np.sin(angle)
    x, y, z = a
    return np.array([
        [c + x * x * (1 - c), x * y * (1 - c) - z * s, x * z * (1 - c) + y * s],
        [y * x * (1 - c) + z * s, c + y * y * (1 - c), y * z * (1 - c) - x * s],
        [z * x * (1 - c) - y * s, z * y * (1 - c) + x * s, c + z * z * (1 - c)],
    ])


def scenario():
    rng = np.random.default_rng(14)
    bv, bf = box_mesh()
    pv, pf = prism_mesh()
    wv, wf = wedge_mesh()
    objects = {
        "1": {"name": "box", "vertices": bv, "faces": bf,
              "info": {"diameter": diameter(bv),
                       "symmetries_discrete": [[-1.0, 0.0, 0.0, 10.0, 0.0, -1.0, 0.0, 0.0,
                                                0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0]]}},
        "2": {"name": "prism", "vertices": pv, "faces": pf,
              "info": {"diameter": diameter(pv),
                       "symmetries_discrete": [[1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0,
                                                0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 1.0]],
                       "symmetries_continuous": [{"axis": [0.0, 0.0, 1.0], "offset": [0.0, 0.0, 0.0]}]}},
        "3": {"name": "wedge", "vertices": wv, "faces": wf, "info": {"diameter": diameter(wv)}},
    }

    def rand_rot():
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        w, x, y, z = q
        return np.array([
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ])

    layout = {
        0: [(1, [-40.0, -10.0, 450.0], 0.9), (1, [35.0, 15.0, 500.0], 0.6), (3, [0.0, 25.0, 420.0], 0.8)],
        1: [(2, [-30.0, 0.0, 480.0], 0.95), (3, [30.0, 5.0, 460.0], 0.5)],
        2: [(1, [-35.0, 10.0, 470.0], 0.05), (2, [10.0, -15.0, 440.0], 0.7), (2, [40.0, 20.0, 520.0], 0.3)],
        3: [(3, [5.0, 5.0, 450.0], 1.0)],
    }
    images = {}
    for im, insts in layout.items():
        gts = []
        for obj, t, vis in insts:
            gts.append({"obj_id": obj, "R": rand_rot().reshape(-1).tolist(), "t": t, "visib_fract": vis})
        images[str(im)] = {"gt": gts}
    # an occluder in front of the wedge of image 1, one over the second box of image 0
    images["1"]["occluders"] = [{"size": 30.0, "t": [52.0, 5.0, 380.0]}]
    images["0"]["occluders"] = [{"size": 20.0, "t": [30.0, 18.0, 400.0]}]
    targets = [
        {"scene_id": 1, "im_id": 0, "obj_id": 1, "inst_count": 2},
        {"scene_id": 1, "im_id": 0, "obj_id": 3, "inst_count": 1},
        {"scene_id": 1, "im_id": 1, "obj_id": 2, "inst_count": 1},
        {"scene_id": 1, "im_id": 1, "obj_id": 3, "inst_count": 1},
        {"scene_id": 1, "im_id": 2, "obj_id": 2, "inst_count": 2},
        {"scene_id": 1, "im_id": 3, "obj_id": 3, "inst_count": 1},
    ]
    ests = []

    def est(im, g, ang, dt, score):
        R = np.array(g["R"]).reshape(3, 3)
        axis = rng.normal(size=3)
        Re = rot(ang, axis) @ R
        te = (np.array(g["t"]) + np.array(dt)).tolist()
        ests.append({"scene_id": 1, "im_id": im, "obj_id": g["obj_id"], "score": score,
                     "R": Re.reshape(-1).tolist(), "t": te, "time": 0.25})

    g0 = images["0"]["gt"]
    est(0, g0[0], 0.05, [2.0, -1.0, 3.0], 0.9)
    est(0, g0[1], 0.15, [6.0, 4.0, -8.0], 0.7)
    est(0, g0[1], 0.02, [1.0, 0.0, 1.0], 0.7)   # tie in score: file order decides
    est(0, g0[0], 0.4, [15.0, 10.0, 20.0], 0.5)  # cut: inst_count is 2
    est(0, g0[2], 0.1, [3.0, 2.0, 10.0], 0.8)
    est(0, g0[2], 0.0, [200.0, 0.0, 0.0], 0.95)  # far off: spheres do not overlap
    g1 = images["1"]["gt"]
    # the prism turned by its continuous symmetry (0.4 rad about its axis) and shifted
    R = np.array(g1[0]["R"]).reshape(3, 3) @ rot(0.4, [0.0, 0.0, 1.0])
    ests.append({"scene_id": 1, "im_id": 1, "obj_id": 2, "score": 0.6, "R": R.reshape(-1).tolist(),
                 "t": (np.array(g1[0]["t"]) + [1.5, -1.0, 4.0]).tolist(), "time": 0.25})
    est(1, g1[0], 0.3, [-4.0, 2.0, 12.0], 0.4)
    est(1, g1[1], 0.08, [2.0, 3.0, -5.0], 0.85)
    g2 = images["2"]["gt"]
    est(2, g2[0], 0.05, [1.0, 1.0, 1.0], 0.99)  # object 1 is no target in image 2
    est(2, g2[1], 0.2, [5.0, -3.0, 6.0], 0.6)
    est(2, g2[2], 0.03, [0.5, 0.5, 2.0], 0.65)
    est(2, g2[1], 0.6, [20.0, 15.0, 30.0], 0.3)
    # image 3: no estimate (a missed target)
    out = {"width": W, "height": H, "cam_K": K, "depth_scale": DEPTH_SCALE,
           "background_z": 700.0, "objects": objects, "images": images,
           "targets": targets, "estimates": ests}
    with open(os.path.join(HERE, "scenario.json"), "w") as f:
        json.dump(out, f, indent=1)
        f.write("\n")


def golden():
    sys.path.insert(0, os.environ.get("BOP_TOOLKIT", "/tmp/boptk"))
    from bop_toolkit_lib import misc, pose_error, pose_matching, score

    sc = json.load(open(os.path.join(HERE, "scenario.json")))
    dep = json.load(open(os.path.join(HERE, "depths.json")))
    Km = np.array(sc["cam_K"], dtype=np.float64).reshape(3, 3)
    models_info = {int(k): v["info"] for k, v in sc["objects"].items()}
    pts = {int(k): np.array(v["vertices"], dtype=np.float64) for k, v in sc["objects"].items()}
    syms = {i: misc.get_symmetry_transformations(models_info[i], 0.01) for i in models_info}

    renders = {}
    for r in dep["renders"]:
        d = np.zeros((sc["height"], sc["width"]), dtype=np.float32)
        flat = d.reshape(-1)
        for idx, v in r["nonzero"]:
            flat[idx] = v
        key = (r["obj_id"], tuple(r["R"]), tuple(r["t"]))
        renders[key] = d

    class StandInRenderer:
        """Returns the depth ra6d rendered for this object and pose."""

        def render_object(self, obj_id, R, t, fx, fy, cx, cy):
            key = (obj_id, tuple(np.asarray(R).reshape(-1).tolist()), tuple(np.asarray(t).reshape(-1).tolist()))
            return {"depth": renders[key]}

    ren = StandInRenderer()
    taus = list(np.arange(0.05, 0.51, 0.05))
    # eval_bop19_pose.py passes taus as str(); eval_calc_errors parses them with float()
    taus = list(map(float, ",".join(map(str, taus)).split(",")))
    delta = 15.0

    scene_gt = {int(im): [{"obj_id": g["obj_id"], "cam_R_m2c": np.array(g["R"]).reshape(3, 3),
                           "cam_t_m2c": np.array(g["t"]).reshape(3, 1)} for g in v["gt"]]
                for im, v in sc["images"].items()}
    scene_gt_info = {int(im): [{"visib_fract": g["visib_fract"]} for g in v["gt"]]
                     for im, v in sc["images"].items()}
    depth_ims = {}
    for im, v in dep["test_depth"].items():
        # the raw 16-bit depth, row-major, as (value, run length) runs
        raw = np.concatenate([np.full(n, val, dtype=np.uint16) for val, n in v["runs"]])
        d = raw.reshape(sc["height"], sc["width"]).astype(np.float32)  # inout.load_depth
        d *= sc["depth_scale"]  # eval_calc_errors.py: depth_im *= depth_scale (float32)
        depth_ims[int(im)] = d

    ests_org = {}
    for e in sc["estimates"]:
        e2 = dict(e)
        e2["R"] = np.array(e["R"], dtype=np.float64).reshape(3, 3)
        e2["t"] = np.array(e["t"], dtype=np.float64).reshape(3, 1)
        ests_org.setdefault(e["scene_id"], {}).setdefault(e["im_id"], {}).setdefault(e["obj_id"], []).append(e2)
    targets_org = {}
    for t in sc["targets"]:
        targets_org.setdefault(t["scene_id"], {}).setdefault(t["im_id"], {})[t["obj_id"]] = t

    # --- scripts/eval_calc_errors.py, localization, n_top = -1, one scene --------------
    errors = {}
    for error_type in ["vsd", "mssd", "mspd"]:
        scene_errs = []
        for im_id, im_targets in targets_org[1].items():
            for obj_id, target in im_targets.items():
                n_top_curr = target["inst_count"]
                obj_ests = ests_org.get(1, {}).get(im_id, {}).get(obj_id, [])
                obj_ests_sorted = sorted(enumerate(obj_ests), key=lambda x: x[1]["score"], reverse=True)
                obj_ests_sorted = obj_ests_sorted[slice(0, n_top_curr)]
                for est_id, est in obj_ests_sorted:
                    R_e, t_e = est["R"], est["t"]
                    errs = {}
                    for gt_id, gt in enumerate(scene_gt[im_id]):
                        if gt["obj_id"] != obj_id:
                            continue
                        R_g, t_g = gt["cam_R_m2c"], gt["cam_t_m2c"]
                        if error_type == "vsd":
                            radius = 0.5 * models_info[obj_id]["diameter"]
                            if not misc.overlapping_sphere_projections(radius, t_e.squeeze(), t_g.squeeze()):
                                e = [1.0] * len(taus)
                            else:
                                e = pose_error.vsd(R_e, t_e, R_g, t_g, depth_ims[im_id], Km, delta, taus,
                                                   True, models_info[obj_id]["diameter"], ren, obj_id, "step")
                        elif error_type == "mssd":
                            if not np.linalg.norm(t_e - t_g) < models_info[obj_id]["diameter"]:
                                e = [float("inf")]
                            else:
                                e = [pose_error.mssd(R_e, t_e, R_g, t_g, pts[obj_id], syms[obj_id])]
                        else:
                            e = [pose_error.mspd(R_e, t_e, R_g, t_g, Km, pts[obj_id], syms[obj_id])]
                        errs[gt_id] = [float(x) for x in e]
                    scene_errs.append({"im_id": im_id, "obj_id": obj_id, "est_id": est_id, "score": est["score"],
                                       "errors": errs, "scene_id": 1,
                                       "gt_visib_fracts": {g: scene_gt_info[im_id][g]["visib_fract"] for g in errs}})
        errors[error_type] = scene_errs

    # --- scripts/eval_calc_scores.py, localization, visib_gt_min = -1 ------------------
    scene_gt_valid = {}
    for im_id, im_targets in targets_org[1].items():
        im_gt, im_gt_info = scene_gt[im_id], scene_gt_info[im_id]
        scene_gt_valid[im_id] = [True] * len(im_gt)
        gt_ids_sorted = sorted(range(len(im_gt)), key=lambda g: im_gt_info[g]["visib_fract"], reverse=True)
        to_add = {o: trg["inst_count"] for o, trg in im_targets.items()}
        for gt_id in gt_ids_sorted:
            o = im_gt[gt_id]["obj_id"]
            if o in to_add and to_add[o] > 0:
                scene_gt_valid[im_id][gt_id] = True
                to_add[o] -= 1
            else:
                scene_gt_valid[im_id][gt_id] = False
    scene_gt_curr = {im: scene_gt[im] for im in targets_org[1]}
    scene_gt_curr_info = {im: scene_gt_info[im] for im in targets_org[1]}

    def recall_of(errs_in, th):
        m = pose_matching.match_poses_scene(1, scene_gt_curr, scene_gt_curr_info, scene_gt_valid,
                                            errs_in, [th], -1)
        s = score.calc_localization_scores([1], [1, 2, 3], m, -1, do_print=False)
        matched = sorted([x["im_id"], x["gt_id"]] for x in m if x["valid"] and x["est_id"] != -1)
        return s["recall"], {int(k): float(v) for k, v in s["obj_recalls"].items()}, matched

    normalized = {}
    for error_type, scene_errs in errors.items():
        errs = json.loads(json.dumps(scene_errs))  # save_json / load_json round trip
        for e in errs:
            e["errors"] = {int(k): v for k, v in e["errors"].items()}
            e["gt_visib_fracts"] = {int(k): v for k, v in e["gt_visib_fracts"].items()}
            if error_type == "mssd":
                d = float(models_info[e["obj_id"]]["diameter"])
                e["errors"] = {g: [x / d for x in v] for g, v in e["errors"].items()}
            if error_type == "mspd":
                factor = 640.0 / sc["width"]
                e["errors"] = {g: [factor * x for x in v] for g, v in e["errors"].items()}
        normalized[error_type] = errs

    ths = {"vsd": [float(str(th)) for th in np.arange(0.05, 0.51, 0.05)],
           "mssd": [float(str(th)) for th in np.arange(0.05, 0.51, 0.05)],
           "mspd": [float(str(th)) for th in np.arange(5, 51, 5)]}
    recalls, obj_recalls, ars, matches = {}, {}, {}, {}
    for error_type in ["vsd", "mssd", "mspd"]:
        comps = len(taus) if error_type == "vsd" else 1
        grid, per_obj, mgrid = [], [], []
        all_r = []
        for j in range(comps):
            errs_j = json.loads(json.dumps([{**e, "errors": {str(g): v for g, v in e["errors"].items()}}
                                            for e in normalized[error_type]]))
            for e in errs_j:
                e["errors"] = {int(g): [v[j]] for g, v in e["errors"].items()}
                e["gt_visib_fracts"] = {int(g): v for g, v in e["gt_visib_fracts"].items()}
            row, orow, mrow = [], [], []
            for th in ths[error_type]:
                r, o, mt = recall_of(errs_j, th)
                row.append(r)
                orow.append(o)
                mrow.append(mt)
                all_r.append(r)
            grid.append(row)
            per_obj.append(orow)
            mgrid.append(mrow)
        recalls[error_type] = grid
        obj_recalls[error_type] = per_obj
        matches[error_type] = mgrid
        ars[error_type] = float(np.mean(all_r))
    out = {
        "bop_toolkit_commit": "cea62d651c7e395b2e1962b9749e4e89693c6ac4",
        "renderer": "stand-in: ra6d's depth maps from depths.json",
        "taus": taus,
        "thresholds": ths,
        "symmetries": {str(i): [{"R": s["R"].reshape(-1).tolist(), "t": s["t"].reshape(-1).tolist()}
                                for s in syms[i]] for i in syms},
        # JSON has no infinity: an infinite error (MSSD, centres a diameter apart) is null
        "errors": {k: [{"im_id": e["im_id"], "obj_id": e["obj_id"], "est_id": e["est_id"], "score": e["score"],
                        "errors": {str(g): [x if np.isfinite(x) else None for x in v]
                                   for g, v in e["errors"].items()}} for e in v]
                   for k, v in normalized.items()},
        # per metric, per error component (tau for VSD), per threshold: matched [im_id, gt_id]
        "matches": matches,
        "recalls": recalls,
        "obj_recalls": {k: [[{str(o): r for o, r in cell.items()} for cell in row] for row in v]
                        for k, v in obj_recalls.items()},
        "ar": ars,
        "ar_bop19": float(np.mean([ars["vsd"], ars["mssd"], ars["mspd"]])),
    }
    with open(os.path.join(HERE, "golden.json"), "w") as f:
        json.dump(out, f, indent=1, allow_nan=True)
        f.write("\n")
    print(json.dumps({"ar": ars, "ar_bop19": out["ar_bop19"]}))


if __name__ == "__main__":
    {"scenario": scenario, "golden": golden}[sys.argv[1]]()
