"""Checking stored PNG / JPEG images without decoding them: format, size, channels, integrity.

Copying images byte for byte (``inspector label``) or passing them on as they are (``inspector
view`` logs the stored bytes into the .rrd) must not carry a damaged or wrong-size image
along. Decoding every image to check it would cost more than the copy itself (2.4 ms per noisy
640x480 PNG); these checks read the headers and, for PNG, verify the CRC of every chunk (a
fraction of a millisecond), which catches truncated, damaged or foreign data.
"""

from __future__ import annotations

import struct

from ._crc import crc32

__all__ = ["check_encoded_image"]

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_PNG_CHUNK = struct.Struct(">I4s")
# JPEG start-of-frame markers (baseline, extended, progressive, lossless; not DHT/JPG/DAC).
_SOF = {0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF}


def check_encoded_image(data: bytes | memoryview, fmt: str) -> tuple[int, int]:
    """Checks one stored image; returns its ``(width, height)`` in pixels.

    Args:
        data: the PNG or JPEG bytes (a ``foxglove.CompressedImage``'s ``data``).
        fmt: ``png``, ``jpeg`` or ``jpg``.

    Raises:
        ValueError: not that format, not mono8 (one 8-bit channel), truncated, or (PNG) a chunk
            whose CRC does not match its data.
    """
    b = bytes(data)
    f = fmt.lower()
    if f == "png":
        return _check_png(b)
    if f in ("jpeg", "jpg"):
        return _check_jpeg(b)
    raise ValueError(f"image format {fmt!r}: expected png or jpeg")


def _check_png(b: bytes) -> tuple[int, int]:
    if not b.startswith(_PNG_SIGNATURE):
        raise ValueError("not PNG data (no PNG signature)")
    pos = len(_PNG_SIGNATURE)
    size: tuple[int, int] | None = None
    while True:
        if pos + _PNG_CHUNK.size > len(b):
            raise ValueError("PNG data is truncated (no IEND chunk)")
        length, kind = _PNG_CHUNK.unpack_from(b, pos)
        body = pos + _PNG_CHUNK.size
        end = body + length
        if end + 4 > len(b):
            raise ValueError(f"PNG data is truncated (in its {kind!r} chunk)")
        (crc,) = struct.unpack_from(">I", b, end)
        if crc32(b[pos + 4 : end]) != crc:
            raise ValueError(
                f"PNG data is damaged: the CRC of its {kind.decode(errors='replace')} chunk "
                "does not match"
            )
        if size is None:
            if kind != b"IHDR" or length != 13:
                raise ValueError("PNG data does not start with its IHDR chunk")
            width, height, depth, colour = struct.unpack_from(">IIBB", b, body)
            if depth != 8 or colour != 0:
                raise ValueError(
                    f"PNG is bit depth {depth}, colour type {colour}: expected mono8 (8-bit "
                    "grayscale, colour type 0)"
                )
            size = (int(width), int(height))
        if kind == b"IEND":
            return size
        pos = end + 4


def _check_jpeg(b: bytes) -> tuple[int, int]:
    if not b.startswith(b"\xff\xd8"):
        raise ValueError("not JPEG data (no start-of-image marker)")
    if not b.rstrip(b"\0").endswith(b"\xff\xd9"):
        raise ValueError("JPEG data is truncated (no end-of-image marker)")
    pos = 2
    while pos + 4 <= len(b):
        if b[pos] != 0xFF:
            raise ValueError(f"JPEG data is damaged (no marker at byte {pos})")
        marker = b[pos + 1]
        if marker == 0xFF:  # fill byte
            pos += 1
            continue
        (length,) = struct.unpack_from(">H", b, pos + 2)
        if marker in _SOF:
            if pos + 10 > len(b):
                break
            _precision, height, width, components = struct.unpack_from(">BHHB", b, pos + 4)
            if components != 1:
                raise ValueError(f"JPEG has {components} channels: expected mono8 (one)")
            return int(width), int(height)
        if marker == 0xDA:  # start of scan before any frame header
            break
        pos += 2 + length
    raise ValueError("JPEG data has no frame header (SOF)")
