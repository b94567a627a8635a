"""The camera's blur at the tags (px), measured from the edges of the detected tags (pure).

A tag's black square meets its white quiet zone along four straight edges. Across an edge a
Gaussian-blurred step is an error function: I(s) = m + h erf(s / (sqrt(2) b)), b the blur's standard
deviation in image px (lens defocus, pixel integration and any motion all add to it). The profiles
across the middle half of each side (bilinear samples along the outward normal) are averaged per
side and fitted; the result is the median over the sides. Used to record the focus at calibration
and to warn when it changes: the detector's sub-pixel corner bias depends on the blur, and sigma
absorbed the bias it had at calibration time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.optimize import least_squares
from scipy.special import erf

HALF_WIDTH_PX = 5.0      # profile from 5 px inside to 5 px outside the edge
SAMPLES = 41             # along the profile
ALONG = 9                # profiles per side (its middle half)


def _side_profile(img: np.ndarray, a: np.ndarray, b: np.ndarray, outward: np.ndarray) -> np.ndarray:
    """Mean intensity across the edge a-b at offsets s in [-HALF_WIDTH_PX, HALF_WIDTH_PX] along outward."""
    s = np.linspace(-HALF_WIDTH_PX, HALF_WIDTH_PX, SAMPLES)
    f = np.linspace(0.25, 0.75, ALONG)
    base = a[None, :] + f[:, None] * (b - a)[None, :]                   # (ALONG, 2)
    pts = base[:, None, :] + s[None, :, None] * outward[None, None, :]   # (ALONG, SAMPLES, 2)
    mx = pts[..., 0].astype(np.float32)
    my = pts[..., 1].astype(np.float32)
    vals = cv2.remap(img.astype(np.float32), mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    out: np.ndarray = vals.mean(axis=0)
    return out


def _fit_edge(s: np.ndarray, prof: np.ndarray) -> float | None:
    """Blur sigma (px) of one edge profile, None when it is no clean dark-to-bright step."""
    lo, hi = float(prof[:5].mean()), float(prof[-5:].mean())
    if hi - lo < 40.0:
        return None

    def resid(p: np.ndarray) -> np.ndarray:
        m, h, s0, b = p
        r: np.ndarray = m + h * erf((s - s0) / (math.sqrt(2.0) * abs(b) + 1e-9)) - prof
        return r

    p0 = np.array([(lo + hi) / 2, (hi - lo) / 2, 0.0, 1.0])
    sol = least_squares(resid, p0, method="lm")
    b = abs(float(sol.x[3]))
    return b if 0.05 < b < HALF_WIDTH_PX / 2 and abs(float(sol.x[2])) < 2.0 else None


def edge_blur_px(image: np.ndarray, tags: dict[int, np.ndarray]) -> float | None:
    """Median blur sigma (px) over the sides of the detected tags ({id: corners (4, 2) px}), or
    None when no side gives a clean edge."""
    if image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    s = np.linspace(-HALF_WIDTH_PX, HALF_WIDTH_PX, SAMPLES)
    found = []
    for c in tags.values():
        c = np.asarray(c, float).reshape(4, 2)
        centre = c.mean(0)
        for k in range(4):
            a, b = c[k], c[(k + 1) % 4]
            d = (b - a) / max(float(np.linalg.norm(b - a)), 1e-9)
            n = np.array([d[1], -d[0]])
            if float(np.dot(n, (a + b) / 2 - centre)) < 0:
                n = -n                                    # outward: black inside, white outside
            v = _fit_edge(s, _side_profile(image, a, b, n))
            if v is not None:
                found.append(v)
    return float(np.median(found)) if found else None


# cornerSubPix's inward (radial) corner bias grows with the blur: measured against the simulator's
# true corners (`shakebot bench --only corners`) it is 0.27 px at a 0.7 px blur and 0.40 px at 1.2 px,
# where the edges measure 0.95 and 1.36 px: 0.31 px of bias per px of MEASURED edge blur. AprilTag's
# edge refinement stays within 0.03 px.
SUBPIX_BIAS_PER_BLUR = 0.31
FOCUS_CHANGE_PX = 0.15     # a change of the measured edge blur beyond this is worth a warning


@dataclass(frozen=True)
class Focus:
    """The tags' sharpness at one reference: edge blur (px, edge_blur_px) and the tag side (px)."""

    blur_px: float
    side_px: float

    def scale_shift(self, other: "Focus") -> float:
        """Fractional change of the tag scale (and so of sigma's validity) that cornerSubPix's bias
        makes between this focus and other: sqrt(2) x the change of the radial bias / the side."""
        return math.sqrt(2.0) * SUBPIX_BIAS_PER_BLUR * (other.blur_px - self.blur_px) / self.side_px

    def warning(self, now: "Focus", what: str = "sigma") -> str | None:
        """A warning when the focus changed since calibration beyond FOCUS_CHANGE_PX, else None."""
        if abs(now.blur_px - self.blur_px) <= FOCUS_CHANGE_PX:
            return None
        return (f"camera focus changed: the tags' edge blur is {now.blur_px:.2f} px, {self.blur_px:.2f} px at "
                f"calibration; the corner detector's bias moves with it, so {what} may be off by about "
                f"{abs(self.scale_shift(now)) * 100:.2f} %: refocus, or recalibrate {what}")


def focus_of(image: np.ndarray, tags: dict[int, np.ndarray]) -> Focus | None:
    """The Focus of one frame's detected tags, None when no edge could be measured."""
    b = edge_blur_px(image, tags)
    if b is None or not tags:
        return None
    side = float(np.mean([np.linalg.norm(np.asarray(c, float) - np.roll(np.asarray(c, float), 1, 0), axis=1).mean()
                          for c in tags.values()]))
    return Focus(blur_px=b, side_px=side)
