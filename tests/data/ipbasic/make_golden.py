"""Golden outputs of IP-Basic's fast fill for `ra6d`'s completion test.

Runs the sequence of OpenCV calls of `fill_in_fast` in kujason/ip_basic
(`ip_basic/depth_map_utils.py`; FFB6D carries a copy) with its defaults
(max_depth 100, DIAMOND_KERNEL_5, no extrapolation, bilateral blur) on a small
synthetic depth map in metres, and writes:

- input.png:        the depth as a 16-bit PNG, 1 mm per unit (0 = no value)
- expected_m.f32:   fill_in_fast's output, little-endian float32 metres, row-major

Usage: pip install "opencv-python-headless<5" numpy && python3 make_golden.py
(made with OpenCV 4.14.0, numpy 2.x).
"""
import cv2
import numpy as np

FULL_KERNEL_5 = np.ones((5, 5), np.uint8)
FULL_KERNEL_7 = np.ones((7, 7), np.uint8)
DIAMOND_KERNEL_5 = np.array(
    [[0, 0, 1, 0, 0], [0, 1, 1, 1, 0], [1, 1, 1, 1, 1], [0, 1, 1, 1, 0], [0, 0, 1, 0, 0]],
    dtype=np.uint8)


def fill_in_fast(depth_map, max_depth=100.0, custom_kernel=DIAMOND_KERNEL_5):
    valid_pixels = depth_map > 0.1
    depth_map[valid_pixels] = max_depth - depth_map[valid_pixels]
    depth_map = cv2.dilate(depth_map, custom_kernel)
    depth_map = cv2.morphologyEx(depth_map, cv2.MORPH_CLOSE, FULL_KERNEL_5)
    empty_pixels = depth_map < 0.1
    dilated = cv2.dilate(depth_map, FULL_KERNEL_7)
    depth_map[empty_pixels] = dilated[empty_pixels]
    depth_map = cv2.medianBlur(depth_map, 5)
    depth_map = cv2.bilateralFilter(depth_map, 5, 1.5, 2.0)
    valid_pixels = depth_map > 0.1
    depth_map[valid_pixels] = max_depth - depth_map[valid_pixels]
    return depth_map


def fixture(w=48, h=40, seed=3):
    """A tilted table, a box and a cylinder on it, noise, holes and false near returns."""
    rng = np.random.default_rng(seed)
    v, u = np.mgrid[0:h, 0:w]
    d = 0.9 + 0.004 * v + 0.001 * u
    d[8:20, 10:24] = 0.72 + 0.002 * u[8:20, 10:24]
    d[((u - 34) ** 2 + (v - 26) ** 2) < 36] = 0.65
    d += rng.normal(0, 0.002, d.shape)
    mm = np.round(d * 1000).astype(np.uint16)
    mm[rng.random(d.shape) < 0.25] = 0          # scattered holes
    mm[14:18, 30:40] = 0                        # a block hole
    mm[0:3, :] = 0                              # a missing top band
    near = rng.random(d.shape) < 0.03           # false returns in front
    mm[near] = np.round(rng.uniform(300, 600, near.sum())).astype(np.uint16)
    return mm


mm = fixture()
cv2.imwrite("input.png", mm)
out = fill_in_fast(mm.astype(np.float32) / 1000.0)
out.astype("<f4").tofile("expected_m.f32")
print(mm.shape, "valid in", (mm > 0).mean(), "valid out", (out > 0).mean())
