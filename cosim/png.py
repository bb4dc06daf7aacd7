"""A drawn canvas written as a PNG file (PNG specification, ISO/IEC 15948): 8-bit RGB, every row
through the "Up" filter (the difference to the row above, computed over the whole image at once)
and deflated at zlib level 1. Pillow's encoder chose a filter row by row and took three to four
times as long for files within 3 % of these (bench/figures.py)."""
from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from PIL import Image

SIGNATURE = b"\x89PNG\r\n\x1a\n"
_RGB, _DEPTH, _UP = 2, 8, 2  # colour type, bits per sample, filter type
_INCHES_PER_METRE = 1.0 / 0.0254


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(data, zlib.crc32(kind)))


def write_png(path: Path, pixels: NDArray[np.uint8], dpi: float, level: int = 1) -> Path:
    """pixels: rows x columns x (RGB or RGBA, the alpha dropped: an opaque figure's carries nothing)."""
    rows, columns = pixels.shape[:2]
    rgb = _rgb(pixels).reshape(rows, 3 * columns)
    filtered = np.empty((rows, 3 * columns + 1), np.uint8)
    filtered[:, 0] = _UP
    filtered[0, 1:] = rgb[0]
    np.subtract(rgb[1:], rgb[:-1], out=filtered[1:, 1:])  # modulo 256, as the filter is defined
    per_metre = int(dpi * _INCHES_PER_METRE + 0.5)
    with open(path, "wb") as file:
        file.write(SIGNATURE)
        file.write(_chunk(b"IHDR", struct.pack(">IIBBBBB", columns, rows, _DEPTH, _RGB, 0, 0, 0)))
        file.write(_chunk(b"pHYs", struct.pack(">IIB", per_metre, per_metre, 1)))
        file.write(_chunk(b"IDAT", zlib.compress(filtered, level)))
        file.write(_chunk(b"IEND", b""))
    return path


def _rgb(pixels: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """The pixels' RGB bytes, contiguous: Pillow packs them out of RGBA in 2 ms where numpy's copy
    of every three bytes in four took 20-27 ms, and subtracting the strided view 90 ms (a figure of
    1920 x 768)."""
    if pixels.shape[2] == 3:
        return np.ascontiguousarray(pixels)
    rows, columns = pixels.shape[:2]
    image = Image.frombuffer("RGBA", (columns, rows), np.ascontiguousarray(pixels), "raw", "RGBA", 0, 1)
    return np.frombuffer(image.tobytes("raw", "RGB"), np.uint8)
