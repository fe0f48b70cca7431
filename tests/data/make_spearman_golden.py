"""Golden Spearman coefficients from scipy.stats.spearmanr on data with many ties.

Run: python3 tests/data/make_spearman_golden.py > tests/data/spearman_golden.json
Attention-like values are rounded to a few levels and errors are whole millimetres, so
both variables have heavy ties; scipy ranks ties by their average (rankdata "average").
"""
import json

import numpy as np
from scipy import stats

rng = np.random.default_rng(42)
cases = []
for k, n in enumerate([10, 57, 300, 2000, 5000]):
    levels = [3, 11, 50, 256, 1000][k]
    a = np.round(rng.random(n) * (levels - 1)) / (levels - 1)
    e = np.round(np.abs(rng.normal(0, 5 + 40 * a * (k % 2 + 0.5)))).astype(int)
    if k == 1:
        e[: n // 2] = 0  # a big tie at zero error
    rho = stats.spearmanr(a, e).statistic
    cases.append({"attention": a.astype(np.float32).tolist(), "error": e.tolist(), "spearman": float(rho)})
print(json.dumps({"source": f"scipy {__import__('scipy').__version__} stats.spearmanr", "cases": cases}))
