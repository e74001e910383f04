"""Pictures of an episode for ``render()``: a small NumPy rasteriser, no plotting library.

The frame has two panels: the plan view (north x up, east y right, equal scale) with the
reference path in grey and the vehicle's track in blue, and the depth z (positive down)
of reference and vehicle against time.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from numpy.typing import NDArray

__all__ = ["TrackCanvas"]

_BG = np.array([255, 255, 255], dtype=np.uint8)
_AXIS = np.array([200, 200, 200], dtype=np.uint8)
_REF = np.array([120, 120, 120], dtype=np.uint8)
_VEH = np.array([31, 119, 180], dtype=np.uint8)
_HEAD = np.array([214, 39, 40], dtype=np.uint8)


def _polyline(
    img: NDArray[np.uint8],
    rows: NDArray[np.float64],
    cols: NDArray[np.float64],
    color: NDArray[np.uint8],
) -> None:
    """Draw a polyline through pixel coordinates (row, col), clipped to the image."""
    if rows.size == 0:
        return
    if rows.size == 1:
        r = np.array([rows[0]])
        c = np.array([cols[0]])
    else:
        dr, dc = np.diff(rows), np.diff(cols)
        n = np.maximum(np.ceil(np.maximum(np.abs(dr), np.abs(dc))), 1).astype(np.int64)
        seg = np.repeat(np.arange(dr.size), n)
        start = np.repeat(np.cumsum(n) - n, n)
        frac = (np.arange(int(n.sum())) - start) / np.repeat(n, n)
        r = np.append(rows[seg] + dr[seg] * frac, rows[-1])
        c = np.append(cols[seg] + dc[seg] * frac, cols[-1])
    ri = np.rint(r).astype(np.int64)
    ci = np.rint(c).astype(np.int64)
    ok = (ri >= 0) & (ri < img.shape[0]) & (ci >= 0) & (ci < img.shape[1])
    img[ri[ok], ci[ok]] = color


def _span(lo: float, hi: float, min_span: float) -> tuple[float, float]:
    mid, half = 0.5 * (lo + hi), max(0.5 * (hi - lo), 0.5 * min_span)
    return mid - 1.08 * half, mid + 1.08 * half


class TrackCanvas:
    """Accumulates an episode's positions and draws them.

    Parameters
    ----------
    height, width : int
        Frame size in pixels (two panels side by side).
    """

    def __init__(self, height: int = 300, width: int = 600) -> None:
        self.height = height
        self.width = width
        self._t: list[float] = []
        self._veh: list[Sequence[float]] = []
        self._ref: list[Sequence[float]] = []

    def add(self, t: float, position: Sequence[float], reference: Sequence[float]) -> None:
        """Append a sample: time [s], vehicle (x, y, z) and reference (x_d, y_d, z_d) [m]."""
        self._t.append(float(t))
        self._veh.append([float(v) for v in position[:3]])
        self._ref.append([float(v) for v in reference[:3]])

    def draw(self) -> NDArray[np.uint8]:
        """The frame, shape (height, width, 3), uint8."""
        h, w = self.height, self.width
        img = np.empty((h, w, 3), dtype=np.uint8)
        img[:] = _BG
        pw = w // 2
        img[:, pw - 1 : pw + 1] = _AXIS
        if not self._t:
            return img
        veh = np.nan_to_num(np.asarray(self._veh, dtype=np.float64))
        ref = np.nan_to_num(np.asarray(self._ref, dtype=np.float64))
        t = np.asarray(self._t, dtype=np.float64)
        m = 10  # margin in pixels
        # Plan view, equal scale: east (y) to the right, north (x) up.
        both = np.vstack([veh, ref])
        ylo, yhi = _span(both[:, 1].min(), both[:, 1].max(), 50.0)
        xlo, xhi = _span(both[:, 0].min(), both[:, 0].max(), 50.0)
        scale = min((pw - 2 * m) / (yhi - ylo), (h - 2 * m) / (xhi - xlo))
        yc, xc = 0.5 * (ylo + yhi), 0.5 * (xlo + xhi)

        def plan(p: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
            return h / 2 - (p[:, 0] - xc) * scale, pw / 2 + (p[:, 1] - yc) * scale

        _polyline(img, *plan(ref), _REF)
        _polyline(img, *plan(veh), _VEH)
        r, c = plan(veh[-1:])
        for dr in (-2, -1, 0, 1, 2):
            _polyline(img, r + dr, c + np.array([-2.0]), _HEAD)
            _polyline(img, r + dr, c + np.array([2.0]), _HEAD)
        # Depth against time, z positive down.
        zlo, zhi = _span(min(veh[:, 2].min(), ref[:, 2].min()), max(veh[:, 2].max(), ref[:, 2].max()), 5.0)
        tlo, thi = t[0], max(t[-1], t[0] + 1.0)

        def depth(z: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
            rows = m + (z - zlo) / (zhi - zlo) * (h - 2 * m)
            cols = pw + m + (t - tlo) / (thi - tlo) * (w - pw - 2 * m)
            return rows, cols

        _polyline(img, *depth(ref[:, 2]), _REF)
        _polyline(img, *depth(veh[:, 2]), _VEH)
        return img
