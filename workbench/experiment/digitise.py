"""`workbench digitise IMAGE ...`: a curve from a plot image, in the experiment-curve format.

Method
------
*Pixel coordinates* are (column, row) of pixel centres, 0-based, origin at the top-left corner, rows
growing downwards -- what image editors show under the cursor.

*Calibration*: two (pixel, value) pairs per axis, read off two ticks far apart. A linear axis maps
``value = v1 + (px - p1) (v2 - v1) / (p2 - p1)``; a log axis does the same with log10(value).

*Extraction by colour*: a pixel matches when its RGB distance (0..441) to the curve colour is at most
``tolerance``. Matching pixels are grouped into pieces that touch within ``link`` pixels (which joins
the dashes of a dashed line); pieces spanning fewer columns than ``min_span`` x the longest piece are
dropped (a legend sample, a stray glyph of the same colour). In every pixel column the matching pixels
form one or more vertical clusters; where there are several, the one nearest to the curve in the
neighbouring columns is taken. The column gives one point, its row from the cluster by ``pick``:

- ``median`` (default): the median row of the matching pixels -- the middle of the stroke;
- ``centre``: the midpoint of the cluster's top and bottom edge;
- ``ridge``: for thick lines, the row deepest inside the stroke (the maximum of the distance to the
  stroke's edge, i.e. its centreline), which stays on the curve where a thick line is steep or bends;
- ``upper`` / ``lower``: for thick lines, the top (bottom) edge moved inwards by half the line width.

The line width is measured (the median stroke height where the curve is flat) unless given. Two
corrections follow (both can be switched off):

- *extrema*: a stroke of width w reaches w/2 above a peak but far below it (both flanks), so the
  median of a narrow impact spike's top column lies below the peak. Where the stroke is taller than
  w + 1 px and its upper (lower) edge is the highest (lowest) within w/2 columns, the point is put at
  that edge moved in by (w - 1)/2;
- *occlusion*: a column whose stroke comes within w/2 + 2 px of foreign ink (another curve drawn on
  top, text, the axes frame) may have part of its stroke hidden; it is left out rather than biased.

*Manual points* (black-and-white figures, overlapping curves): a list of pixel points picked by
hand, converted with the same calibration.

*Output*: ``<name>.csv`` (header ``t,<probe>``, values in the figure's units, provenance as ``#``
lines), a ``source.toml`` stub declaring the curve (filled in automatically: how it was digitised;
to fill in by hand: citation, figure, licence, time origin -- the loader refuses ``TODO`` values),
and ``<name>_overlay.png``: the image with the extracted points drawn on it, to check by eye.

Limitations: one curve per run; no interpolation over left-out columns (dash gaps, crossings, a
legend box). A legend sample of a dashed line that sits where the curve is hidden can be taken for
the curve -- use ``--exclude`` boxes and look at the overlay. A black curve matches the axes frame and
the text too: give ``--region`` inside the frame (or use manual points). Antialiasing and JPEG
artefacts shift colours: raise ``--tolerance`` if too few pixels match (``--list-colours`` helps).
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from workbench.errors import InputError
from .source import PRESSURE_UNITS, SOURCE_FILE, TIME_UNITS

PICKS = ("median", "centre", "ridge", "upper", "lower")
MAX_DISTANCE = math.sqrt(3) * 255.0


# --------------------------------------------------------------------------------------------
# calibration
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class AxisCalibration:
    """Pixel <-> value map of one axis from two reference pairs (linear or log10)."""

    p1: float
    v1: float
    p2: float
    v2: float
    log: bool = False

    @classmethod
    def from_pairs(cls, pairs, *, log: bool = False, option: str = "--x-cal", size: int | None = None,
                   source=None) -> "AxisCalibration":
        allowed = f"{option} PIXEL VALUE given twice, at two different pixels with two different values"
        if pairs is None or len(pairs) != 2:
            n = 0 if pairs is None else len(pairs)
            raise InputError(source, option, f"needs exactly two pixel/value pairs, got {n}", allowed)
        try:
            (p1, v1), (p2, v2) = [(float(a), float(b)) for a, b in pairs]
        except (TypeError, ValueError):
            raise InputError(source, option, f"not numbers: {pairs!r}", allowed) from None
        if not all(math.isfinite(v) for v in (p1, v1, p2, v2)):
            raise InputError(source, option, "holds a non-finite number", allowed)
        if p1 == p2:
            raise InputError(source, option, f"both pairs are at pixel {p1:g}", allowed)
        if v1 == v2:
            raise InputError(source, option, f"both pairs have the value {v1:g}", allowed)
        if log and (v1 <= 0 or v2 <= 0):
            raise InputError(source, option, f"a log axis needs positive values, got {v1:g} and {v2:g}", allowed)
        if size is not None:
            for p in (p1, p2):
                if not -0.5 <= p <= size - 0.5:
                    raise InputError(source, option, f"pixel {p:g} lies outside the image (0 .. {size - 1})", allowed)
        return cls(p1, v1, p2, v2, log)

    def _v(self, v):
        return np.log10(v) if self.log else np.asarray(v, dtype=float)

    def value(self, px) -> np.ndarray:
        px = np.asarray(px, dtype=float)
        a, b = self._v(self.v1), self._v(self.v2)
        u = a + (px - self.p1) * (b - a) / (self.p2 - self.p1)
        return 10.0 ** u if self.log else u

    def pixel(self, value) -> np.ndarray:
        a, b = self._v(self.v1), self._v(self.v2)
        return self.p1 + (self._v(value) - a) * (self.p2 - self.p1) / (b - a)

    def describe(self) -> str:
        kind = "log10" if self.log else "linear"
        return f"{kind}: pixel {self.p1:g} = {self.v1:g}, pixel {self.p2:g} = {self.v2:g}"


# --------------------------------------------------------------------------------------------
# image and colour
# --------------------------------------------------------------------------------------------


def load_image(path: str | Path) -> np.ndarray:
    """The image as an (H, W, 3) uint8 RGB array, transparency composited on white."""
    from PIL import Image, UnidentifiedImageError

    path = Path(path)
    if not path.is_file():
        raise InputError(path, None, "image file not found", "a PNG (or JPEG, ...) plot image")
    try:
        with Image.open(path) as im:
            im.load()
            rgba = im.convert("RGBA")
    except (UnidentifiedImageError, OSError) as err:
        raise InputError(path, None, f"not an image file that can be read ({err.__class__.__name__})",
                         "a PNG (or JPEG, ...) plot image") from None
    a = np.asarray(rgba, dtype=np.float64)
    alpha = a[..., 3:4] / 255.0
    rgb = a[..., :3] * alpha + 255.0 * (1.0 - alpha)
    return np.clip(np.rint(rgb), 0, 255).astype(np.uint8)


def parse_colour(text: str, source=None) -> tuple[int, int, int]:
    """'#1f77b4', '1f77b4', '31,119,180' or a matplotlib colour name ('tab:blue', 'red')."""
    s = str(text).strip()
    allowed = "'#rrggbb', 'r,g,b' (0-255) or a colour name such as red, tab:blue"
    if "," in s:
        try:
            rgb = tuple(int(v) for v in s.split(","))
        except ValueError:
            raise InputError(source, "--colour", f"{text!r} is not a colour", allowed) from None
        if len(rgb) != 3 or not all(0 <= v <= 255 for v in rgb):
            raise InputError(source, "--colour", f"{text!r} is not a colour", allowed)
        return rgb  # type: ignore[return-value]
    from matplotlib.colors import to_rgb

    if len(s) == 6 and all(c in "0123456789abcdefABCDEF" for c in s):
        s = "#" + s
    try:
        r, g, b = to_rgb(s)
    except ValueError:
        raise InputError(source, "--colour", f"{text!r} is not a colour", allowed) from None
    return int(round(r * 255)), int(round(g * 255)), int(round(b * 255))


def hex_colour(rgb) -> str:
    return "#{:02x}{:02x}{:02x}".format(*(int(v) for v in rgb))


def colour_distance(img: np.ndarray, rgb) -> np.ndarray:
    d = img.astype(np.float32) - np.asarray(rgb, dtype=np.float32)
    return np.sqrt((d * d).sum(axis=-1))


def list_colours(img: np.ndarray, n: int = 10) -> list[tuple[str, int]]:
    """The most frequent clearly coloured (not white/grey/black) colours, as (hex, pixel count).

    Colours are quantised to 16 levels per channel, which groups a line's core pixels together; shades
    within distance 60 of a more frequent listed colour are left out.
    """
    flat = img.reshape(-1, 3).astype(np.int32)
    spread = flat.max(axis=1) - flat.min(axis=1)
    dark = flat.max(axis=1) < 40
    keep = (spread >= 60) | dark
    q = flat[keep] // 16
    if q.size == 0:
        return []
    codes = q[:, 0] * 256 + q[:, 1] * 16 + q[:, 2]
    uniq, counts = np.unique(codes, return_counts=True)
    order = np.argsort(counts)[::-1]
    kept = flat[keep]
    out: list[tuple[str, int]] = []
    seen: list[np.ndarray] = []
    for code in order:
        colour = np.median(kept[codes == uniq[code]], axis=0)
        if any(np.linalg.norm(colour - c) < 60 for c in seen):
            continue  # a shade of a colour already listed (anti-aliasing)
        seen.append(colour)
        out.append((hex_colour(colour), int(counts[code])))
        if len(out) == n:
            break
    return out


# --------------------------------------------------------------------------------------------
# extraction
# --------------------------------------------------------------------------------------------


Box = tuple[int, int, int, int]


def _check_box(box, shape, option: str, source) -> Box:
    allowed = f"{option} X0 Y0 X1 Y1 (pixel columns X0 <= X1, rows Y0 <= Y1, inside the image)"
    try:
        x0, y0, x1, y1 = (int(round(float(v))) for v in box)
    except (TypeError, ValueError):
        raise InputError(source, option, f"not four numbers: {box!r}", allowed) from None
    h, w = shape[:2]
    if not (0 <= x0 <= x1 < w and 0 <= y0 <= y1 < h):
        raise InputError(source, option, f"box {x0} {y0} {x1} {y1} is empty or outside the {w} x {h} image", allowed)
    return x0, y0, x1, y1


def _column_clusters(mask: np.ndarray, link: int) -> list[list[tuple[int, int]]]:
    """Per column, the vertical clusters of True pixels as (top, bottom) rows (gaps <= link merged)."""
    h, w = mask.shape
    padded = np.zeros((h + 2, w), dtype=np.int8)
    padded[1:-1] = mask
    edge = np.diff(padded, axis=0)
    s_rows, s_cols = np.nonzero(edge == 1)
    e_rows, e_cols = np.nonzero(edge == -1)
    order_s = np.lexsort((s_rows, s_cols))
    order_e = np.lexsort((e_rows, e_cols))
    starts, cols = s_rows[order_s], s_cols[order_s]
    ends = e_rows[order_e] - 1
    out: list[list[tuple[int, int]]] = [[] for _ in range(w)]
    for top, bottom, col in zip(starts.tolist(), ends.tolist(), cols.tolist()):
        runs = out[col]
        if runs and top - runs[-1][1] - 1 <= link:
            runs[-1] = (runs[-1][0], bottom)
        else:
            runs.append((top, bottom))
    return out


def _interval_gap(a: tuple[int, int], b: tuple[int, int]) -> int:
    return max(0, max(a[0], b[0]) - min(a[1], b[1]))


def _track(clusters: list[list[tuple[int, int]]]) -> list[tuple[int, int] | None]:
    """One cluster per column: single ones as they are, otherwise the nearest to the curve nearby."""
    w = len(clusters)
    chosen: list[tuple[int, int] | None] = [c[0] if len(c) == 1 else None for c in clusters]
    if all(c is None for c in chosen):
        # no unambiguous column: start from the largest cluster anywhere
        best = max(((b - a, i, (a, b)) for i, cl in enumerate(clusters) for a, b in cl), default=None)
        if best is None:
            return chosen
        chosen[best[1]] = best[2]
    assigned = np.array([c is not None for c in chosen])
    for sweep in (range(w), range(w - 1, -1, -1)):
        last: tuple[int, int] | None = None
        for i in sweep:
            if chosen[i] is not None:
                last = chosen[i]
                continue
            if not clusters[i]:
                continue
            ref = last
            if ref is None:
                idx = np.flatnonzero(assigned)
                ref = chosen[int(idx[np.argmin(np.abs(idx - i))])]
            chosen[i] = min(clusters[i], key=lambda c: (_interval_gap(c, ref), abs(c[0] + c[1] - ref[0] - ref[1])))
            assigned[i] = True
            last = chosen[i]
    return chosen


@dataclass
class Extraction:
    """Pixel points of one curve (cols, rows) and what was found on the way."""

    cols: np.ndarray
    rows: np.ndarray
    n_matching: int
    line_width: float | None = None
    info: dict = field(default_factory=dict)


def extract_by_colour(img: np.ndarray, rgb, *, tolerance: float = 60.0, pick: str = "median",
                      line_width: float | None = None, region: Box | None = None, exclude=(),
                      link: int = 3, min_span: float = 0.1, extrema: bool = True, drop_occluded: bool = True,
                      source=None) -> Extraction:
    """One point per pixel column along the curve of colour ``rgb`` (method in the module docstring)."""
    from scipy import ndimage

    if not 0 <= tolerance <= MAX_DISTANCE:
        raise InputError(source, "--tolerance", f"{tolerance:g} is out of range", f"0 .. {MAX_DISTANCE:.0f}")
    if pick not in PICKS:
        raise InputError(source, "--pick", f"unknown value {pick!r}", " | ".join(PICKS))
    if link < 0 or not 0 <= min_span <= 1:
        raise InputError(source, "--link/--min-span", f"got {link!r}, {min_span!r}", "link >= 0, 0 <= min-span <= 1")
    if line_width is not None and not line_width > 0:
        raise InputError(source, "--line-width", f"must be > 0 px, got {line_width:g}")
    dist = colour_distance(img, rgb)
    mask = dist <= tolerance
    if region is not None:
        x0, y0, x1, y1 = _check_box(region, img.shape, "--region", source)
        inside = np.zeros_like(mask)
        inside[y0: y1 + 1, x0: x1 + 1] = True
        mask &= inside
    for box in exclude or ():
        x0, y0, x1, y1 = _check_box(box, img.shape, "--exclude", source)
        mask[y0: y1 + 1, x0: x1 + 1] = False
    n_matching = int(mask.sum())
    if n_matching == 0:
        closest = float(dist.min())
        where = np.unravel_index(int(np.argmin(dist)), dist.shape)
        hints = ", ".join(c for c, _ in list_colours(img, 5)) or "none (a black-and-white figure: use --points)"
        raise InputError(source, "--colour", f"no pixels within tolerance {tolerance:g} of {hex_colour(rgb)} "
                         f"{'in the searched region ' if region is not None or exclude else ''}"
                         f"(closest: {hex_colour(img[where])} at distance {closest:.0f}, pixel {where[1]},{where[0]})",
                         f"a colour of the image (most frequent: {hints}) or a larger --tolerance")

    # pieces touching within `link` px; drop the short ones (legend samples, glyphs)
    if link > 0:
        grown = ndimage.binary_dilation(mask, structure=np.ones((2 * link + 1, 2 * link + 1), dtype=bool))
    else:
        grown = mask
    labels, n = ndimage.label(grown, structure=np.ones((3, 3), dtype=bool))
    labels = np.where(mask, labels, 0)
    if n > 1 and min_span > 0:
        cols_idx = np.nonzero(mask)[1]
        lab = labels[mask]
        lo = ndimage.minimum(cols_idx, lab, index=np.arange(1, n + 1))
        hi = ndimage.maximum(cols_idx, lab, index=np.arange(1, n + 1))
        span = np.where(np.isfinite(lo), np.asarray(hi) - np.asarray(lo) + 1, 0)
        keep = np.r_[False, span >= min_span * span.max()]
        mask &= keep[labels]

    # first pass: the line width; second pass: bridge vertical gaps up to two line widths in a column
    # (where another curve crosses this one and hides a piece of its stroke)
    clusters, chosen, cols_a, tops_a, bottoms_a, medians_a = _column_points(mask, link, rgb, source)
    width = float(line_width) if line_width is not None else stroke_width(cols_a, tops_a, bottoms_a, medians_a)
    gap = max(link, int(math.ceil(2.0 * width)))
    if gap > link:
        clusters, chosen, cols_a, tops_a, bottoms_a, medians_a = _column_points(mask, gap, rgb, source)
    half = 0.5 * (width - 1.0)
    if pick == "median":
        rows = medians_a
    elif pick == "centre":
        rows = 0.5 * (tops_a + bottoms_a)
    elif pick == "ridge":
        rows = ridge_rows(mask, cols_a, tops_a, bottoms_a)
    elif pick == "upper":
        rows = np.minimum(tops_a + half, bottoms_a)
    else:
        rows = np.maximum(bottoms_a - half, tops_a)
    n_corrected = 0
    if extrema and pick in ("median", "centre", "ridge"):
        rows, n_corrected = correct_extrema(cols_a, tops_a, bottoms_a, rows, width)
    n_occluded = 0
    if drop_occluded:
        keep = ~_occluded(img, rgb, tolerance, mask, cols_a, tops_a, bottoms_a, width)
        n_occluded = int((~keep).sum())
        if keep.sum() >= 2:
            cols_a, rows = cols_a[keep], rows[keep]
    info = {"columns_with_colour": int(sum(1 for cl in clusters if cl)), "extrema_corrected": n_corrected,
            "occluded_dropped": n_occluded,
            "ambiguous_columns": int(sum(1 for cl in clusters if len(cl) > 1)), "pieces": int(n)}
    return Extraction(cols_a, rows, n_matching, width, info)


def _foreign_ink(pixels: np.ndarray, rgb, tolerance: float) -> np.ndarray:
    """True for pixels of another curve or of text: coloured or dark, and neither this curve's colour
    nor a blend of it with the white background (its anti-aliased edge). Grey grid lines are not ink."""
    px = pixels.astype(np.float32)
    c = np.asarray(rgb, dtype=np.float32)
    white = np.full(3, 255.0, dtype=np.float32)
    seg = white - c
    u = np.clip(((px - c) @ seg) / float(seg @ seg or 1.0), 0.0, 1.0)
    off_blend = np.linalg.norm(px - (c + u[..., None] * seg), axis=-1) > tolerance
    colourful = (px.max(axis=-1) - px.min(axis=-1)) >= 50
    dark = px.max(axis=-1) < 100
    return off_blend & (colourful | dark)


def _occluded(img, rgb, tolerance, mask, cols, tops, bottoms, width) -> np.ndarray:
    """Columns whose stroke comes within half a line width + 2 px of foreign ink (a crossing curve drawn
    on top, text, the axes frame): part of the stroke may be hidden there, so the point is left out
    rather than biased."""
    h = img.shape[0]
    margin = 2 + int(math.ceil(0.5 * width))
    out = np.zeros(len(cols), dtype=bool)
    for k, (c, top, bottom) in enumerate(zip(cols.astype(int), tops.astype(int), bottoms.astype(int))):
        lo, hi = max(0, top - margin), min(h - 1, bottom + margin)
        column = img[lo: hi + 1, c]
        inside_gap = ~mask[lo: hi + 1, c]
        out[k] = bool(np.any(_foreign_ink(column[inside_gap], rgb, tolerance)))
    return out


def _column_points(mask, gap, rgb, source):
    clusters = _column_clusters(mask, gap)
    chosen = _track(clusters)
    cols, tops, bottoms, medians = [], [], [], []
    for c, cl in enumerate(chosen):
        if cl is None:
            continue
        top, bottom = cl
        rows_here = np.flatnonzero(mask[top: bottom + 1, c]) + top
        cols.append(c)
        tops.append(top)
        bottoms.append(bottom)
        medians.append(float(np.median(rows_here)))
    if len(cols) < 2:
        raise InputError(source, "--colour", f"only {len(cols)} pixel column(s) of {hex_colour(rgb)} found",
                         "a curve at least two pixels wide; check --region/--exclude/--tolerance")
    return (clusters, chosen, np.array(cols, float), np.array(tops, float), np.array(bottoms, float),
            np.array(medians))


def ridge_rows(mask, cols, tops, bottoms) -> np.ndarray:
    """Per column, the row where the stroke is deepest: the maximum of the distance to the nearest
    non-matching pixel (the stroke's centreline, also where a thick line is steep or bends); the middle
    of the rows within 0.5 px of that maximum."""
    from scipy.ndimage import distance_transform_edt

    depth = distance_transform_edt(np.pad(mask, 1))[1:-1, 1:-1]
    rows = np.empty(len(cols))
    for k, (c, top, bottom) in enumerate(zip(cols.astype(int), tops.astype(int), bottoms.astype(int))):
        d = depth[top: bottom + 1, c]
        best = np.flatnonzero(d >= d.max() - 0.5)
        rows[k] = top + 0.5 * (best[0] + best[-1])
    return rows


def stroke_width(cols, tops, bottoms, medians) -> float:
    """The line width in px: the median stroke height where the curve is locally flat.

    A stroke of width w crossing a column with slope s is about w sqrt(1 + s^2) + |s| tall, so only
    columns whose neighbours' centres differ by at most 1 px are used (all columns if there are few).
    """
    heights = bottoms - tops + 1.0
    if len(cols) >= 3:
        adjacent = (cols[2:] - cols[:-2]) == 2
        flat = adjacent & (np.abs(medians[2:] - medians[:-2]) <= 1.0)
        if flat.sum() >= 5:
            return float(np.median(heights[1:-1][flat]))
    return float(np.percentile(heights, 10))


def correct_extrema(cols, tops, bottoms, rows, width: float) -> tuple[np.ndarray, int]:
    """At a peak or trough, the stroke's edge moved inwards by half the line width.

    A thick stroke covers the curve +- w/2 around it, so at a column where the curve has a maximum the
    matching pixels reach w/2 above it but far below it (both flanks): their median lies below the
    peak. Where the stroke is taller than w + 1 px and its upper (lower) edge is at least as high (low)
    as in the columns within w/2 on either side, the point is put at that edge + (-) (w - 1)/2 instead.
    """
    rows = rows.copy()
    n = len(cols)
    k = max(1, int(round(0.5 * width)))
    if n < 2 * k + 1:
        return rows, 0
    half = 0.5 * (width - 1.0)
    i = np.arange(k, n - k)
    adjacent = (cols[i + k] - cols[i - k]) == 2 * k
    tall = (bottoms[i] - tops[i] + 1.0) > width + 1.0
    peak = adjacent & tall
    trough = adjacent & tall
    for j in range(1, k + 1):
        peak &= (tops[i] <= tops[i - j]) & (tops[i] <= tops[i + j])
        trough &= (bottoms[i] >= bottoms[i - j]) & (bottoms[i] >= bottoms[i + j])
    only_peak, only_trough = peak & ~trough, trough & ~peak
    rows[i[only_peak]] = tops[i[only_peak]] + half
    rows[i[only_trough]] = bottoms[i[only_trough]] - half
    return rows, int(only_peak.sum() + only_trough.sum())


def parse_points(text: str | None = None, file: str | Path | None = None, source=None) -> tuple[np.ndarray, np.ndarray]:
    """Manual pixel points 'X,Y X,Y ...' (or ';'-separated), or a file of X,Y lines ('#' comments, optional header)."""
    allowed = "pixel points as X,Y pairs: --points '102,340 130,310 ...' or --points-file FILE (one X,Y per line)"
    items: list[str] = []
    where = source
    if file is not None:
        file = Path(file)
        where = file
        if not file.is_file():
            raise InputError(file, "--points-file", "file not found", allowed)
        for ln in file.read_text(encoding="utf-8").splitlines():
            s = ln.strip()
            if s and not s.startswith("#"):
                items.append(s)
        if items and not _is_point(items[0]):
            items = items[1:]  # a header line
    if text is not None:
        items += text.replace(";", " ").split()
    pts = []
    for it in items:
        if not _is_point(it):
            raise InputError(where, "--points", f"{it!r} is not a pixel point X,Y", allowed)
        a, b = it.replace("\t", ",").split(",")[:2]
        pts.append((float(a), float(b)))
    if len(pts) < 2:
        raise InputError(where, "--points", f"only {len(pts)} point(s)", allowed)
    p = np.array(pts)
    order = np.argsort(p[:, 0], kind="stable")
    p = p[order]
    dup = np.flatnonzero(np.diff(p[:, 0]) == 0)
    if dup.size:
        raise InputError(where, "--points", f"two points in pixel column {p[dup[0], 0]:g}",
                         "one point per column (time must increase)")
    return p[:, 0], p[:, 1]


def _is_point(s: str) -> bool:
    parts = s.replace("\t", ",").split(",")
    if len(parts) < 2:
        return False
    try:
        return all(math.isfinite(float(v)) for v in parts[:2])
    except ValueError:
        return False


# --------------------------------------------------------------------------------------------
# the whole command
# --------------------------------------------------------------------------------------------


@dataclass
class DigitiseResult:
    t: np.ndarray
    value: np.ndarray
    cols: np.ndarray
    rows: np.ndarray
    csv: Path
    overlay: Path
    source_toml: Path
    source_written: str  # "created", "appended" or "unchanged"
    method: str
    line_width: float | None = None


def digitise(image: str | Path, *, x_cal, y_cal, x_log: bool = False, y_log: bool = False,
             colour: str | None = None, tolerance: float = 60.0, pick: str = "median",
             line_width: float | None = None, region=None, exclude=(), link: int = 3, min_span: float = 0.1,
             extrema: bool = True, drop_occluded: bool = True, points: str | None = None,
             points_file: str | Path | None = None,
             probe: str = "p", name: str | None = None, out: str | Path | None = None,
             t_unit: str = "s", p_unit: str = "Pa", time_offset: float = 0.0, force: bool = False) -> DigitiseResult:
    """Digitise one curve of ``image`` and write CSV + source.toml stub + overlay (see the module docstring)."""
    from workbench.files import atomic_write_text

    image = Path(image)
    img = load_image(image)
    h, w = img.shape[:2]
    xc = AxisCalibration.from_pairs(x_cal, log=x_log, option="--x-cal", size=w, source=image)
    yc = AxisCalibration.from_pairs(y_cal, log=y_log, option="--y-cal", size=h, source=image)
    if t_unit not in TIME_UNITS:
        raise InputError(None, "--t-unit", f"unknown unit {t_unit!r}", " | ".join(TIME_UNITS))
    if p_unit not in PRESSURE_UNITS:
        raise InputError(None, "--p-unit", f"unknown unit {p_unit!r}", " | ".join(PRESSURE_UNITS))
    from .source import _NAME_RE

    if not _NAME_RE.match(probe):
        raise InputError(None, "--probe", f"{probe!r} is not a probe name", "letters, digits, '_', '-', '.'")
    name = name or image.stem
    if not _NAME_RE.match(name):
        raise InputError(None, "--name", f"{name!r} is not a usable curve name", "letters, digits, '_', '-', '.'")
    if (colour is None) == (points is None and points_file is None):
        raise InputError(None, "--colour", "give either --colour (extract by colour) or --points/--points-file "
                         "(manual pixel points)", "one of the two")

    width = None
    if colour is not None:
        rgb = parse_colour(colour)
        ex = extract_by_colour(img, rgb, tolerance=tolerance, pick=pick, line_width=line_width, region=region,
                               exclude=exclude, link=link, min_span=min_span, extrema=extrema,
                               drop_occluded=drop_occluded, source=image)
        cols, rows, width = ex.cols, ex.rows, ex.line_width
        method = (f"extracted by colour {hex_colour(rgb)} (RGB distance <= {tolerance:g}), one point per pixel "
                  f"column, row = {pick} of the matching pixels"
                  + (f" (line width {width:.1f} px)" if pick in ("upper", "lower") else "")
                  + (f", peaks/troughs at the stroke edge -+ half the {width:.1f} px line width "
                     f"({ex.info['extrema_corrected']} columns)"
                     if extrema and pick in ("median", "centre", "ridge") else "")
                  + (f", region {tuple(region)}" if region else "")
                  + (f", excluded {[tuple(b) for b in exclude]}" if exclude else "")
                  + (f", {ex.info['occluded_dropped']} columns where another curve or text touches the stroke "
                     "left out" if drop_occluded else "")
                  + f"; {len(cols)} points from {ex.n_matching} matching pixels")
    else:
        cols, rows = parse_points(points, points_file, source=image)
        method = f"{len(cols)} pixel points picked by hand"
    t = xc.value(cols)
    v = yc.value(rows)
    order = np.argsort(t, kind="stable")  # a reversed x axis
    t, v, cols, rows = t[order], v[order], cols[order], rows[order]
    if np.any(np.diff(t) <= 0):
        raise InputError(image, "--x-cal", "two points map to the same time", "a calibration with distinct pixels")

    out = Path(out) if out is not None else Path.cwd() / f"{image.stem}-digitised"
    out.mkdir(parents=True, exist_ok=True)
    csv = out / f"{name}.csv"
    overlay = out / f"{name}_overlay.png"
    if csv.exists() and not force:
        raise InputError(csv, None, "already exists", "another --name, or --force to overwrite")
    sha = hashlib.sha256(image.read_bytes()).hexdigest()
    today = _dt.date.today().isoformat()
    how = (f"digitised with `workbench digitise` on {today} from {image.name} (sha256 {sha[:16]}...): "
           f"x axis {xc.describe()}; y axis {yc.describe()}; {method}.")
    header = (f"# {name}: digitised from {image.name} ({w} x {h} px, sha256 {sha})\n"
              f"# {how}\n# t in {t_unit}, {probe} in {p_unit} (as on the figure); see source.toml\n")
    body = "t," + probe + "\n" + "".join(f"{a:.8g},{b:.8g}\n" for a, b in zip(t, v))
    atomic_write_text(csv, header + body)
    draw_overlay(img, cols, rows, overlay, xc=xc, yc=yc)
    toml_path, written = _write_source_stub(out, name, csv.name, probe, t_unit, p_unit, time_offset, how)
    return DigitiseResult(t, v, cols, rows, csv, overlay, toml_path, written, method, width)


def _contrast_colour(img: np.ndarray, cols, rows) -> tuple[int, int, int]:
    """A marker colour far from the colours under the points."""
    ci = np.clip(np.rint(cols).astype(int), 0, img.shape[1] - 1)
    ri = np.clip(np.rint(rows).astype(int), 0, img.shape[0] - 1)
    under = img[ri, ci].astype(float).mean(axis=0)
    options = [(255, 0, 255), (0, 200, 255), (255, 140, 0), (0, 0, 0), (0, 200, 0)]
    return max(options, key=lambda c: np.linalg.norm(np.array(c) - under))


def draw_overlay(img: np.ndarray, cols, rows, path: Path, *, xc: AxisCalibration | None = None,
                 yc: AxisCalibration | None = None) -> Path:
    """Write the image with the extracted points (line + rings) and the calibration marks drawn on it."""
    from PIL import Image, ImageDraw

    im = Image.fromarray(img).convert("RGB")
    d = ImageDraw.Draw(im)
    colour = _contrast_colour(img, cols, rows)
    pts = list(zip(np.asarray(cols, float).tolist(), np.asarray(rows, float).tolist()))
    if len(pts) > 1:
        d.line(pts, fill=colour, width=1)
    step = max(1, len(pts) // 150)
    for x, y in pts[::step]:
        d.ellipse([x - 2.5, y - 2.5, x + 2.5, y + 2.5], outline=colour, width=1)
    h, w = img.shape[:2]
    mark = (220, 0, 0)
    for cal, axis in ((xc, "x"), (yc, "y")):
        if cal is None:
            continue
        for p, v in ((cal.p1, cal.v1), (cal.p2, cal.v2)):
            if axis == "x":
                d.line([(p, h - 12), (p, h - 1)], fill=mark, width=1)
                d.text((p + 2, h - 12), f"{v:g}", fill=mark)
            else:
                d.line([(0, p), (11, p)], fill=mark, width=1)
                d.text((13, p - 6), f"{v:g}", fill=mark)
    tmp = path.with_name(f".{path.name}.tmp")
    im.save(tmp, format="PNG")
    tmp.replace(path)
    return path


# The stub is written as text, not with tomli-w: it carries comments for the user to fill in
# (the time offset's meaning, what to check), which tomli-w cannot write.
def _write_source_stub(out: Path, name: str, csv_name: str, probe: str, t_unit: str, p_unit: str,
                       time_offset: float, how: str) -> tuple[Path, str]:
    """Create source.toml (a stub to fill in) or append this curve to an existing one."""
    from workbench.files import atomic_write_text

    path = out / SOURCE_FILE
    curve = (f'\n[[curve]]\nname = "{name}"\nfile = "{csv_name}"\nkind = "series"\nprobe = "{probe}"\n'
             f'columns = {{ t = "t", {probe} = "{probe}" }}\nunits = {{ t = "{t_unit}", p = "{p_unit}" }}\n'
             f"time_offset = {time_offset!r}  # s added to t to put it on the simulation's time origin\n"
             f'description = """{_toml_text(how)}"""\n')
    if path.exists():
        text = path.read_text(encoding="utf-8")
        if f'file = "{csv_name}"' in text:
            return path, "unchanged"
        atomic_write_text(path, text.rstrip("\n") + "\n" + curve)
        return path, "appended"
    stub = f'''# Experiment source written by `workbench digitise`: fill in every TODO before use (docs/experiment.md).
# The loader refuses TODO values: a curve without provenance is not compared with anything.
title = "TODO: a short name, e.g. Hinatsu et al. (2001) Case 1, pressure at P1"
citation = "TODO: the full reference of the figure's source (authors, title, venue, year, page)"
figure = "TODO: which figure or table, e.g. Fig. 3(a); and the paper's own source of the data if it names one"
obtained = "digitised"
how = """{_toml_text(how)} TODO: add who digitised it."""
time_origin = "TODO: what t = 0 is on the figure and how it relates to the simulation's t = 0 (set time_offset)"
sampling = "one point per pixel column of the figure (or the hand-picked points)"
uncertainty = "TODO: e.g. +-1 pixel of the figure = ... s and ... Pa, plus the uncertainty the source states"
licence = "TODO: the licence of the figure / your permission to use the digitised values"

[units]
t = "{t_unit}"
p = "{p_unit}"
'''
    atomic_write_text(path, stub + curve)
    return path, "created"


def _toml_text(s: str) -> str:
    return s.replace("\\", "\\\\").replace('"""', '\\"\\"\\"')
