"""Where the intact records of an MCAP file end: the line between a torn tail and damage.

An MCAP file is a magic, then records framed as ``opcode (1 byte) | length (u64 LE) | body``,
then (once finalised) a Footer and the magic again. A writer killed mid-record leaves one last
record that runs past the end of the file: that is a torn tail, and everything before it can be
read. Walking the frames (9 bytes read, then a seek per record) finds that point without
decoding anything, so a reader can tell a record cut short by a kill (skipped) from a complete
record whose contents are damaged (a CRC or decompression error: reported).
:func:`intact_prefix` closes the intact part with a Footer and the magic, so a stream reader
ends there cleanly and any error it meets is damage.
"""

from __future__ import annotations

import os
import struct
from typing import BinaryIO

from mcap.exceptions import InvalidMagic
from mcap.opcode import Opcode

MAGIC = b"\x89MCAP0\r\n"
_FRAME = struct.Struct("<BQ")
_FOOTER = struct.pack("<BQQQI", Opcode.FOOTER, 20, 0, 0, 0) + MAGIC
"""A Footer record with no summary (start offsets 0, no CRC), then the closing magic."""


def intact_length(stream: BinaryIO) -> tuple[int, bool]:
    """Where the last complete record ends, and whether that record is the Footer.

    (0, False) for a stream cut inside the magic; :class:`~mcap.exceptions.InvalidMagic` if it
    does not start with the MCAP magic. The stream is left at an undefined position.
    """
    size = stream.seek(0, os.SEEK_END)
    stream.seek(0)
    magic = stream.read(len(MAGIC))
    if len(magic) < len(MAGIC) and MAGIC.startswith(magic):
        return 0, False  # cut inside the magic itself
    if magic != MAGIC:
        raise InvalidMagic(magic)
    offset = len(MAGIC)
    while offset + _FRAME.size <= size:
        stream.seek(offset)
        opcode, length = _FRAME.unpack(stream.read(_FRAME.size))
        end = offset + _FRAME.size + length
        if end > size:
            break  # the record a kill cut short
        offset = end
        if opcode == Opcode.FOOTER:
            return offset, True
    return offset, False


def intact_prefix(stream: BinaryIO) -> tuple[bytes, bool]:
    """The intact records of the file, then a Footer (its own, or one appended if it had
    none) and the magic; and whether the file had a torn tail."""
    end, has_footer = intact_length(stream)
    stream.seek(0)
    data = stream.read(end) if end else MAGIC
    if has_footer:
        return data + MAGIC, False
    return data + _FOOTER, True
