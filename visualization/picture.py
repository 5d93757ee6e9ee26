"""Around the arena: a colour bar for the overlay, a run card, side by side, and image bytes.

All numpy (text through ``lettering``), cheap enough for every frame of the app or a video.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from functools import cache

import numpy as np
from PIL import Image, features

from swarm_forage.visualization import lettering
from swarm_forage.visualization.render import (
    MODE_COLOURS,
    MODE_NAMES,
    OUTLINE,
    PUCK,
    Overlay,
    Renderer,
)

PAPER = 255  # white, as one byte: np.full with a scalar is much faster than with a colour
INK, FAINT = (33, 37, 41), (108, 117, 125)
FORMATS = ("webp", "png")  # what ``encode`` writes: lossless, fast, read by every browser


def paper(height: int, width: int) -> np.ndarray:
    return np.full((height, width, 3), PAPER, np.uint8)


def number(value: float) -> str:
    """A value for a label: whole numbers bare, small ones with one decimal; never "-0"
    (a Q-value of -0.0, or one that rounds to nothing)."""
    digits = 0 if value == int(value) or abs(value) >= 100 else 1
    text = f"{value:.{digits}f}"
    return text[1:] if text.startswith("-") and float(text) == 0 else text


def colour_bar(renderer: Renderer, overlay: Overlay, width: int, height: int = 42) -> np.ndarray:
    """A horizontal colour bar (``height`` x ``width``) for ``overlay``: title, colours, values.

    The scale is ``renderer.scaled(overlay)``'s, the one the frame was drawn with. Discrete
    overlays show one swatch per count.
    """
    overlay = renderer.scaled(overlay)
    image = paper(height, width)
    lettering.write(image, 4, 1, overlay.label, INK, 11)
    top, bottom, left, right = 17, 28, 4, width - 4
    low, high = overlay.low, overlay.high
    lut = overlay.colours
    if overlay.discrete:
        counts = np.arange(round(low), round(high) + 1)
        step = (right - left) / max(len(counts), 1)
        for k, count in enumerate(counts):
            frac = 0.0 if high == low else (count - low) / (high - low)
            x0, x1 = int(left + k * step), int(left + (k + 1) * step) - 2
            image[top:bottom, x0:x1] = lut[round(frac * (len(lut) - 1))]
            lettering.write(image, x0 + 2, bottom, str(count), INK, 11)
        return image
    span = np.linspace(0, len(lut) - 1, right - left).round().astype(np.int64)
    image[top:bottom, left:right] = lut[span][None, :, :]
    lettering.write(image, left, bottom, number(low), INK, 11)
    text = number(high)
    lettering.write(image, right - lettering.width(text, 11), bottom, text, INK, 11)
    return image


@cache
def _legend(width: int, size: int) -> np.ndarray:
    """The robots' colours by mode and the puck's, in rows that fit ``width``."""
    line = lettering.line_height(size) + 2
    r = size // 2 - 1
    y, x = np.mgrid[0 : 2 * r + 1, 0 : 2 * r + 1]
    dot = (x - r) ** 2 + (y - r) ** 2 <= r * r
    rim = dot & ((x - r) ** 2 + (y - r) ** 2 > (r - 1.2) ** 2)
    entries = [(MODE_COLOURS[m], MODE_NAMES[m]) for m in MODE_COLOURS] + [(PUCK, "puck")]
    placed, x0, row = [], 6, 0
    for colour, name in entries:
        span = 2 * r + 5 + lettering.width(name, size) + 8
        if x0 + span > width and x0 > 6:
            x0, row = 6, row + 1
        placed.append((x0, row, colour, name))
        x0 += span
    image = paper(line * (row + 1), width)
    for x0, row, colour, name in placed:
        top = row * line + (line - dot.shape[0]) // 2
        block = image[top : top + dot.shape[0], x0 : x0 + dot.shape[1]]
        block[dot] = colour
        block[rim] = OUTLINE
        lettering.write(image, x0 + 2 * r + 5, row * line, name, INK, size)
    image.setflags(write=False)
    return image


def card(lines: Sequence[str], width: int, legend: bool = True, size: int = 12) -> np.ndarray:
    """A run card: ``lines`` of text (the first darker), then (``legend``) the colour key."""
    line = lettering.line_height(size) + 2
    image = paper(6 + line * len(lines), width)
    for k, text in enumerate(lines):
        lettering.write(image, 6, 3 + k * line, text, INK if k == 0 else FAINT, size)
    return stack([image, _legend(width, size)]) if legend else image


def stack(parts: Sequence[np.ndarray], gap: int = 0) -> np.ndarray:
    """Images one below the other, left-aligned on paper, ``gap`` pixels apart."""
    width = max(p.shape[1] for p in parts)
    out = paper(sum(p.shape[0] for p in parts) + gap * (len(parts) - 1), width)
    y = 0
    for part in parts:
        out[y : y + part.shape[0], : part.shape[1]] = part
        y += part.shape[0] + gap
    return out


def beside(parts: Sequence[np.ndarray], gap: int = 12) -> np.ndarray:
    """Images side by side, top-aligned on paper, ``gap`` pixels apart."""
    height = max(p.shape[0] for p in parts)
    out = paper(height, sum(p.shape[1] for p in parts) + gap * (len(parts) - 1))
    x = 0
    for part in parts:
        out[: part.shape[0], x : x + part.shape[1]] = part
        x += part.shape[1] + gap
    return out


def pad(image: np.ndarray, multiple: int = 2) -> np.ndarray:
    """``image`` padded with paper to a multiple of ``multiple`` pixels each way (video codecs)."""
    h, w = image.shape[:2]
    height, width = -(-h // multiple) * multiple, -(-w // multiple) * multiple
    if (height, width) == (h, w):
        return image
    out = paper(height, width)
    out[:h, :w] = image
    return out


@cache
def image_format(fmt: str = "webp") -> str:
    """The format ``encode(..., fmt)`` writes here: WebP falls back to PNG without libwebp."""
    if fmt not in FORMATS:
        raise ValueError(f"unknown image format {fmt!r} (known: {', '.join(FORMATS)})")
    return "webp" if fmt == "webp" and features.check("webp") else "png"


def encode(image: np.ndarray, fmt: str = "webp") -> bytes:
    """Lossless image bytes: WebP (the fastest and smallest here) or PNG."""
    out = io.BytesIO()
    if image_format(fmt) == "webp":
        Image.fromarray(image).save(out, "WEBP", lossless=True, method=0, quality=0)
    else:
        Image.fromarray(image).save(out, "PNG", compress_level=1)
    return out.getvalue()
