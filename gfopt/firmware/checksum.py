"""The LPC17xx vector-table checksum (entry 7) in .bin and .elf images.

The boot ROM starts user code only when the first eight 32-bit words of the
vector table sum to zero (mod 2^32), so word 7 (offset 0x1C) must hold the
two's complement of the sum of words 0-6.  lpc21isp and the mbed drag-and-drop
loader expect images that already carry it.
"""

from __future__ import annotations

import struct

from gfopt.errors import GfoptError

__all__ = ["vector_checksum", "patch_bin", "verify_bin", "patch_elf", "verify_elf", "elf_words_at"]

CHECKSUM_INDEX = 7
_WORDS = struct.Struct("<8I")


def vector_checksum(words: tuple[int, ...] | list[int]) -> int:
    """The value of word 7 that makes words 0-7 sum to zero mod 2^32."""
    return (-sum(words[:CHECKSUM_INDEX])) & 0xFFFFFFFF


def patch_bin(image: bytes) -> bytes:
    """`image` (a raw binary loaded at address 0) with word 7 set to the checksum."""
    if len(image) < _WORDS.size:
        raise GfoptError(
            f"image is {len(image)} bytes, shorter than a vector table", where="firmware image"
        )
    words = list(_WORDS.unpack_from(image))
    words[CHECKSUM_INDEX] = vector_checksum(words)
    return _WORDS.pack(*words) + image[_WORDS.size :]


def verify_bin(image: bytes) -> bool:
    """True when the first eight words of `image` sum to zero mod 2^32."""
    return len(image) >= _WORDS.size and sum(_WORDS.unpack_from(image)) & 0xFFFFFFFF == 0


def _vector_offset(elf: bytes) -> int:
    """File offset of load address 0 in a little-endian ELF32 image."""
    if elf[:4] != b"\x7fELF" or elf[4] != 1 or elf[5] != 1:
        raise GfoptError("not a little-endian 32-bit ELF file", where="firmware image")
    (e_phoff,) = struct.unpack_from("<I", elf, 28)
    e_phentsize, e_phnum = struct.unpack_from("<HH", elf, 42)
    for k in range(e_phnum):
        p_type, p_offset, _vaddr, p_paddr, p_filesz = struct.unpack_from(
            "<5I", elf, e_phoff + k * e_phentsize
        )
        if p_type == 1 and p_paddr <= 0 < p_paddr + p_filesz - _WORDS.size + 1:
            return p_offset - p_paddr
    raise GfoptError(
        "no loadable segment holds the vector table at address 0", where="firmware image"
    )


def elf_words_at(elf: bytes) -> tuple[int, ...]:
    """The first eight vector-table words as stored in the ELF file."""
    return _WORDS.unpack_from(elf, _vector_offset(elf))


def patch_elf(elf: bytes) -> bytes:
    """`elf` with vector-table word 7 set to the checksum (in the segment loaded at 0)."""
    offset = _vector_offset(elf)
    patched = patch_bin(elf[offset : offset + _WORDS.size])
    return elf[:offset] + patched + elf[offset + _WORDS.size :]


def verify_elf(elf: bytes) -> bool:
    """True when the ELF's vector-table words 0-7 sum to zero mod 2^32."""
    return sum(elf_words_at(elf)) & 0xFFFFFFFF == 0
