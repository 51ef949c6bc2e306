"""How generated things are named: C identifiers, file stems, content hashes.

Shared by the code generators (file names, the C symbol prefix) and the runtime (cache
entries, the symbols it loads), so both always agree.
"""

from __future__ import annotations

import hashlib

STEM_LENGTH = 64  # characters of the model name kept in file names and C symbols
STEM_HASH_LENGTH = 8  # hex digits of the name's SHA-256 that follow a capped stem


def identifier(name: str) -> str:
    """A C identifier fragment from any text: ASCII letters, digits and '_' only."""
    text = "".join(ch if ch.isascii() and (ch.isalnum() or ch == "_") else "_" for ch in name)
    return text or "model"


def file_stem(name: str) -> str:
    """The stem of a model's generated file names and of its C symbol prefix
    ``ptmc_<stem>_``: the sanitised model name, or, beyond :data:`STEM_LENGTH` characters,
    its first :data:`STEM_LENGTH` characters, ``_`` and :data:`STEM_HASH_LENGTH` hex digits
    of the SHA-256 of the whole name (file names stay well under the usual 255-byte limit
    with the cache's key and suffixes; distinct long names keep distinct stems)."""
    text = identifier(name)
    if len(text) <= STEM_LENGTH:
        return text
    digest = hashlib.sha256(name.encode("utf-8")).hexdigest()[:STEM_HASH_LENGTH]
    return f"{text[:STEM_LENGTH]}_{digest}"


def symbol_prefix(name: str) -> str:
    """The prefix of every public C name of a model: ``ptmc_<file_stem>_``."""
    return f"ptmc_{file_stem(name)}_"


def content_hash(*parts: str) -> str:
    """16 hex digits of the SHA-256 of the parts (each followed by a NUL byte)."""
    digest = hashlib.sha256()
    for part in parts:
        digest.update(part.encode())
        digest.update(b"\0")
    return digest.hexdigest()[:16]
