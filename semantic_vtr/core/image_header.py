"""What an encoded image's header claims: its size, read before decoding, so that a small file
or message claiming an image of gigabytes is refused instead of allocated (the nodes'
``CompressedImage`` input, ``semantic-vtr detect``'s image files)."""
from __future__ import annotations

__all__ = ['HEADER_BYTES', 'MAX_IMAGE_PIXELS', 'claimed_size']

HEADER_BYTES = 65536  # where a JPEG's start of frame or a PNG's IHDR is found
MAX_IMAGE_PIXELS = 8192 * 8192  # larger images are refused


def claimed_size(head: bytes) -> tuple[int, int] | None:
    """The (width, height) a PNG's or a baseline/progressive JPEG's header claims (read
    before decoding: a small file may claim an image of gigabytes), None if not found."""
    if head[:8] == b'\x89PNG\r\n\x1a\n' and len(head) >= 24:
        return int.from_bytes(head[16:20], 'big'), int.from_bytes(head[20:24], 'big')
    i = 2 if head[:2] == b'\xff\xd8' else len(head)
    while i + 9 <= len(head) and head[i] == 0xFF:
        marker, length = head[i + 1], int.from_bytes(head[i + 2:i + 4], 'big')
        if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):  # a start of frame
            return int.from_bytes(head[i + 7:i + 9], 'big'), \
                int.from_bytes(head[i + 5:i + 7], 'big')
        i += 2 + length
    return None
