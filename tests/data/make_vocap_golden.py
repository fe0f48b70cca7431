"""Golden AUC values from the YCB-Video toolbox's VOCap, as FFB6D ports it
(ffb6d/lib/utils/basic_utils.py: cal_auc / VOCap), on random error sets.

Run: python3 tests/data/make_vocap_golden.py > tests/data/vocap_golden.json
Errors are in metres in FFB6D (max 0.1); ra6d works in mm (max 100): the AUC is the same.
"""
import json
import numpy as np


def VOCap(rec, prec):
    idx = np.where(rec != np.inf)
    if len(idx[0]) == 0:
        return 0
    rec = rec[idx]
    prec = prec[idx]
    mrec = np.array([0.0] + list(rec) + [0.1])
    mpre = np.array([0.0] + list(prec) + [prec[-1]])
    for i in range(1, prec.shape[0]):
        mpre[i] = max(mpre[i], mpre[i - 1])
    i = np.where(mrec[1:] != mrec[:-1])[0] + 1
    ap = np.sum((mrec[i] - mrec[i - 1]) * mpre[i]) * 10
    return ap


def cal_auc(add_dis, max_dis=0.1):
    D = np.array(add_dis)
    D[np.where(D > max_dis)] = np.inf
    D = np.sort(D)
    n = len(add_dis)
    acc = np.cumsum(np.ones((1, n)), dtype=np.float32) / n
    return VOCap(D, acc) * 100


rng = np.random.default_rng(0)
cases = []
for k in range(12):
    n = int(rng.integers(1, 60))
    e = rng.gamma(2.0, 0.02 + 0.01 * k, size=n)  # metres
    e[rng.random(n) < 0.1] = np.inf  # missing estimates
    if k % 3 == 0:
        e = np.round(e, 3)  # ties
    errors_mm = [None if not np.isfinite(v) else float(v * 1000.0) for v in e]
    cases.append({"errors_mm": errors_mm, "auc_percent": float(cal_auc(list(e)))})
print(json.dumps({"source": "FFB6D cal_auc/VOCap (float32 accuracy as in FFB6D)", "cases": cases}, indent=1))
