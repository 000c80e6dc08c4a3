"""CRC-32 (IEEE, zlib's) of chunks and PNG chunks: ISA-L's when installed (about 4x faster, a
quarter of a millisecond per MiB), else zlib's. Both give the same values."""

from __future__ import annotations

try:
    from isal.isal_zlib import crc32 as crc32
except ImportError:  # pragma: no cover - isal is a dependency; zlib is the fallback
    from zlib import crc32 as crc32

__all__ = ["crc32"]
