"""Marker segmentation: colour thresholds, connected components, sub-pixel centroids.

A marker colour is a range of HSV hue (degrees; a range with ``hue_min > hue_max`` wraps
through 0, as red does) with lower bounds on saturation and value (0..1). Candidates are
the connected components of the thresholded image whose area and shape pass
:class:`BlobLimits`.

The centroid is sub-pixel: around each component, every pixel is weighted by how much of
the marker it holds, estimated by unmixing its colour into the marker's and the window's one
or two background colours (linear in the covered fraction for the edge pixels of a sharp or
blurred marker, also where the marker sits near the edge of a body on water). Pixel (row i,
column j) has its centre at (j + 0.5, i + 0.5).
"""

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from fish_tracker.errors import TrackerError


@dataclass(frozen=True)
class MarkerColour:
    """HSV range of a marker: hue in degrees (wraps if min > max), saturation and value 0..1."""

    hue_min: float
    hue_max: float
    sat_min: float = 0.45
    val_min: float = 0.25

    def check(self, name):
        for field in ('hue_min', 'hue_max'):
            v = getattr(self, field)
            if not 0 <= v <= 360:
                raise TrackerError(f'{name}: {field} must be 0..360 degrees, received {v}')
        for field in ('sat_min', 'val_min'):
            v = getattr(self, field)
            if not 0 <= v <= 1:
                raise TrackerError(f'{name}: {field} must be 0..1, received {v}')
        return self


#: Defaults: a red front marker and a green rear marker.
RED = MarkerColour(340.0, 20.0, 0.45, 0.25)
GREEN = MarkerColour(85.0, 165.0, 0.40, 0.25)


@dataclass(frozen=True)
class BlobLimits:
    """Area (pixels) and shape limits of a marker's component."""

    min_area: float = 6.0
    max_area: float = 5000.0
    min_fill: float = 0.4  # area over bounding-box area (a disc: pi/4)
    max_aspect: float = 2.5  # longer over shorter bounding-box side


@dataclass(frozen=True)
class Blob:
    """A candidate marker: sub-pixel centre (u, v), weighted area, shape figures."""

    u: float
    v: float
    area: float
    fill: float
    aspect: float

    @property
    def uv(self):
        return np.array([self.u, self.v])


def hue_saturation_value(rgb):
    """(..., 3) uint8 RGB -> hue (deg), saturation, value (0..1) as float32 arrays."""
    x = rgb.astype(np.float32)
    r, g, b = x[..., 0], x[..., 1], x[..., 2]
    mx = np.maximum(np.maximum(r, g), b)
    mn = np.minimum(np.minimum(r, g), b)
    c = mx - mn
    safe = np.where(c > 0, c, 1.0)
    hue = (
        np.where(
            mx == r,
            ((g - b) / safe) % 6.0,
            np.where(mx == g, (b - r) / safe + 2.0, (r - g) / safe + 4.0),
        )
        * 60.0
    )
    hue = np.where(c > 0, hue, 0.0)
    sat = np.where(mx > 0, c / np.where(mx > 0, mx, 1.0), 0.0)
    return hue, sat, mx / 255.0


def colour_masks(rgb, colours):
    """Boolean masks of the pixels of ``rgb`` within each of ``colours``' HSV ranges.

    Value and saturation are tested on the whole image with integer operations (one max
    and min of the channels shared by all colours); the hue is computed only for the few
    pixels that pass them.
    """
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    mx = np.maximum(np.maximum(r, g), b)
    chroma = mx - np.minimum(np.minimum(r, g), b)
    masks = []
    for colour in colours:
        sat_lut = np.ceil(colour.sat_min * np.arange(256)).astype(np.uint8)
        candidate = (
            (mx >= math.ceil(colour.val_min * 255.0)) & (chroma >= sat_lut[mx]) & (chroma > 0)
        )
        idx = np.nonzero(candidate)
        if idx[0].size:
            hue, _, _ = hue_saturation_value(rgb[idx])
            if colour.hue_min <= colour.hue_max:
                ok = (hue >= colour.hue_min) & (hue <= colour.hue_max)
            else:
                ok = (hue >= colour.hue_min) | (hue <= colour.hue_max)
            candidate[tuple(i[~ok] for i in idx)] = False
        masks.append(candidate)
    return masks


def colour_mask(rgb, colour):
    """Boolean mask of the pixels of ``rgb`` within ``colour``'s HSV range."""
    return colour_masks(rgb, [colour])[0]


def bright_mask(grey, threshold):
    """Boolean mask of the pixels of a mono image at or above ``threshold`` (0..1)."""
    return grey >= threshold * 255.0


def components(mask):
    """Labels and bounding-box slices of the 8-connected components of ``mask``."""
    labels, n = ndimage.label(mask, structure=np.ones((3, 3), dtype=bool))
    return labels, ndimage.find_objects(labels) if n else []


def _dilate(mask):
    """``ndimage.binary_dilation(mask)`` (the 4-neighbour cross, once), without its overhead
    on the small patches of a marker."""
    out = mask.copy()
    out[1:] |= mask[:-1]
    out[:-1] |= mask[1:]
    out[:, 1:] |= mask[:, :-1]
    out[:, :-1] |= mask[:, 1:]
    return out


def _erode(mask):
    """``ndimage.binary_erosion(mask)`` (the cross, once; outside the patch counts as 0)."""
    out = mask.copy()
    out[0] = out[-1] = False
    out[:, 0] = out[:, -1] = False
    out[1:] &= mask[:-1]
    out[:-1] &= mask[1:]
    out[:, 1:] &= mask[:, :-1]
    out[:, :-1] &= mask[:, 1:]
    return out


def _coverage(patch, inside, others, foreign=None):
    """Per-pixel covered fraction of a marker in ``patch`` (float weights 0..1).

    The window's pixels outside the marker hold one or two background colours
    (:func:`_backgrounds`: a grey body beside water, say). Every pixel is unmixed into the
    marker's colour and those backgrounds by least squares, so an edge pixel that mixes the
    marker with either background, or the two backgrounds, gets the marker's share alone: a
    water pixel beside a marker on a grey body is no part of the marker.

    ``foreign``: pixels of another marker's colour beside this one. Its colour then joins
    as another end member, so an edge pixel that mixes the two markers is weighted by the
    marker's share alone (not pulled down by the other's).
    """
    x = patch.astype(np.float32)
    if x.ndim == 2:
        x = x[..., None]
    busy = inside | others if foreign is None else inside | others | foreign
    outside = ~_dilate(busy)
    if outside.sum() < 3:
        return inside.astype(np.float32)
    backgrounds = _backgrounds(x[outside])
    background = backgrounds[0]
    marker = _marker_colour(x, inside, background)
    span = marker - background
    norm = float(span @ span)
    if norm < 1.0:
        return inside.astype(np.float32)
    members = [span] + [b - background for b in backgrounds[1:]]
    if foreign is not None and foreign.any() and x.shape[-1] == 3:
        members.append(x[foreign].mean(axis=0) - background)
    d = x - background
    while len(members) > 1:
        e = np.array(members, dtype=np.float64)
        gram = e @ e.T
        # well posed only when no end member is (nearly) a mix of the others
        if np.linalg.det(gram) > 0.05 * np.prod(np.diag(gram)):
            # least squares d = a span + sum_k c_k member_k; a is the marker's share
            w = d @ (e.T @ np.linalg.inv(gram)[:, 0]).astype(np.float32)
            return _denoised(w, outside, others).astype(np.float32)
        members.pop()
    return _denoised((d @ span) / norm, outside, others)


def _marker_colour(x, inside, background):
    """The marker's own colour: the mean of its pixels farthest from the background (its
    eroded core on a large marker; on a marker of a few pixels, blurred, the core's mean
    still holds background, and the weights of the edge pixels would come out too high)."""
    pixels = x[inside]
    core = _erode(inside)
    n = max(int(core.sum()), 1)
    if n >= 9:
        return x[core].mean(axis=0)
    far = np.argsort(((pixels - background) ** 2).sum(axis=1))[-min(n + 1, len(pixels)) :]
    return pixels[far].mean(axis=0)


def _backgrounds(pixels):
    """The background colours of a window's outside pixels (N, C): the median, or, when
    they fall into two clusters farther apart than their noise (a body's edge in the
    window), the two clusters' medians, the larger first. Two means, a few rounds."""
    first = np.median(pixels, axis=0)
    if pixels.shape[1] < 3 or len(pixels) < 8:
        return [first]
    a, b = first, pixels[np.argmax(((pixels - first) ** 2).sum(axis=1))]
    for _ in range(4):
        near_b = ((pixels - b) ** 2).sum(axis=1) < ((pixels - a) ** 2).sum(axis=1)
        n_b = int(near_b.sum())
        if n_b < 3 or len(pixels) - n_b < 3:
            return [first]
        a, b = np.median(pixels[~near_b], axis=0), np.median(pixels[near_b], axis=0)
    residual = np.where(near_b[:, None], pixels - b, pixels - a)
    sigma = 1.4826 * _median(np.abs(residual).ravel())
    if float(np.linalg.norm(a - b)) < max(5.0 * sigma, 12.0):
        return [first]
    return [a, b] if n_b <= len(pixels) - n_b else [b, a]


def _median(values):
    """The (upper) median of a 1-d array, without ``np.median``'s overhead on a few pixels."""
    k = values.size // 2
    return float(np.partition(values, k)[k])


def _denoised(w, outside, others):
    """Weights clipped to 0..1, less the sensor noise: the background pixels' spread of the
    weight (a robust sigma) is subtracted from every weight and the rest rescaled, so the
    many background pixels of a small marker's window add little noise to its centroid."""
    sigma = 1.4826 * _median(np.abs(w[outside] - _median(w[outside])))
    t = min(2.0 * sigma, 0.5)
    w = np.clip((w - t) / (1.0 - t), 0.0, 1.0)
    w[others] = 0.0
    return w


def find_blobs(image, mask, limits, offset=(0, 0), pad=3, frame_shape=None, exclude=None):
    """Candidate markers among the components of ``mask`` (both of shape H x W).

    Args:
        image: the pixels (H, W, 3) or (H, W) the mask came from (for the coverage weights).
        mask: boolean (H, W).
        limits: :class:`BlobLimits`.
        offset: (row, column) of ``image[0, 0]`` in the full frame.
        pad: pixels around a component that take part in its weighted centroid.
        frame_shape: (H, W) of the full frame when ``image`` is a patch of it: a component
            that touches a patch edge inside the frame is cut off, so it is skipped (the
            search that made the patch finds it whole from another patch).
        exclude: optional boolean (H, W) of pixels of other markers' colours: no background,
            and their colour is unmixed from the marker's in the edge pixels they share.

    Returns:
        list of :class:`Blob` in full-frame pixel coordinates, largest first.
    """
    labels, slices = components(mask)
    blobs = []
    h, w = mask.shape
    for label, sl in enumerate(slices, start=1):
        if sl is None:
            continue
        rows, cols = sl
        if frame_shape is not None and _clipped(rows, cols, h, w, offset, frame_shape):
            continue
        bh, bw = rows.stop - rows.start, cols.stop - cols.start
        comp = labels[sl] == label
        area = float(comp.sum())
        if not (limits.min_area <= area <= limits.max_area):
            continue
        fill = area / (bh * bw)
        aspect = max(bh, bw) / max(min(bh, bw), 1)
        if fill < limits.min_fill or aspect > limits.max_aspect:
            continue
        r0, r1 = max(rows.start - pad, 0), min(rows.stop + pad, h)
        c0, c1 = max(cols.start - pad, 0), min(cols.stop + pad, w)
        lab = labels[r0:r1, c0:c1]
        inside = lab == label
        others = (lab != 0) & ~inside
        foreign = None if exclude is None else exclude[r0:r1, c0:c1] & ~inside
        weights = _coverage(image[r0:r1, c0:c1], inside, others, foreign)
        total = float(weights.sum())
        if total <= 0:
            continue
        ii, jj = np.mgrid[r0:r1, c0:c1]
        u = float((weights * (jj + 0.5)).sum() / total) + offset[1]
        v = float((weights * (ii + 0.5)).sum() / total) + offset[0]
        blobs.append(Blob(u, v, total, fill, aspect))
    blobs.sort(key=lambda b: -b.area)
    return blobs


def _clipped(rows, cols, h, w, offset, frame_shape):
    top, left = offset
    fh, fw = frame_shape
    return (
        (rows.start == 0 and top > 0)
        or (cols.start == 0 and left > 0)
        or (rows.stop == h and top + h < fh)
        or (cols.stop == w and left + w < fw)
    )
