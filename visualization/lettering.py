"""Text on numpy images, fast enough for every frame: glyphs rastered once, then blended.

Pillow draws a line of text in about a millisecond here; a frame of the app or a video carries a
dozen. So each character is rastered once per size with Pillow's bundled font (the same pixels
on every machine), a line is the glyphs side by side at their advances, and the line's mask is
blended into the image in one numpy operation.
"""

from __future__ import annotations

from functools import cache, lru_cache

import numpy as np
from PIL import Image, ImageDraw, ImageFont


@cache
def font(size: int) -> ImageFont.ImageFont | ImageFont.FreeTypeFont:
    """Pillow's bundled font at ``size`` pixels (its fixed bitmap font without FreeType)."""
    try:
        return ImageFont.load_default(size)
    except ImportError:  # pragma: no cover - Pillow built without FreeType
        return ImageFont.load_default()


@cache
def line_height(size: int) -> int:
    ascent, descent = font(size).getmetrics()
    return ascent + descent


@cache
def _glyph(char: str, size: int) -> tuple[np.ndarray, float]:
    """One character's coverage (height x width, 0-255) and its advance in pixels."""
    face = font(size)
    advance = face.getlength(char)
    image = Image.new("L", (int(np.ceil(advance)) + 2, line_height(size)), 0)
    ImageDraw.Draw(image).text((0, 0), char, font=face, fill=255)
    return np.asarray(image), advance


@lru_cache(maxsize=2048)
def mask(text: str, size: int = 12) -> np.ndarray:
    """The coverage of a line of text (height x width, float 0-1)."""
    height = line_height(size)
    glyphs = [_glyph(c, size) for c in text]
    starts = np.concatenate([[0.0], np.cumsum([a for _, a in glyphs])])
    out = np.zeros((height, int(np.ceil(starts[-1])) + 2), np.uint8)
    for (pixels, _), x in zip(glyphs, starts, strict=False):
        x0 = round(x)
        region = out[:, x0 : x0 + pixels.shape[1]]
        np.maximum(region, pixels[:, : region.shape[1]], out=region)
    coverage = out.astype(np.float32) / 255
    coverage.setflags(write=False)
    return coverage


def width(text: str, size: int = 12) -> int:
    """How many pixels wide ``text`` is drawn."""
    return mask(text, size).shape[1]


def write(
    image: np.ndarray,
    x: int,
    y: int,
    text: str,
    colour: tuple[int, int, int] = (33, 37, 41),
    size: int = 12,
) -> int:
    """Draw ``text`` into ``image`` (H, W, 3 uint8) with its top-left at (x, y), clipped to the
    image; returns the x just after it."""
    if not text:
        return x
    cover = mask(text, size)
    h, w = cover.shape
    top, left = max(y, 0), max(x, 0)
    bottom, right = min(y + h, image.shape[0]), min(x + w, image.shape[1])
    if bottom <= top or right <= left:
        return x + w
    a = cover[top - y : bottom - y, left - x : right - x, None]
    region = image[top:bottom, left:right]
    region[...] = (region * (1 - a) + np.asarray(colour, np.float32) * a + 0.5).astype(np.uint8)
    return x + w
