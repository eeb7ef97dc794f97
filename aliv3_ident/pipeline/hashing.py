"""Content hashes of the stage cache: a file's bytes, a canonical JSON, the package's source code.

A stage is up to date when the hash of everything it reads (its logs' bytes, settings, upstream
keys, the code) equals the one recorded in the manifest; these are the hashes it is made of.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from aliv3_ident import __version__

__all__ = ["sha256_file", "sha256_json", "code_hash", "PKG_DIRS"]

#: the source trees whose files make :func:`code_hash`
PKG_DIRS = [Path(__file__).resolve().parents[1], Path(__file__).resolve().parents[2] / "sim"]


def sha256_file(path: Path) -> str:
    """Hex sha256 of a file's bytes (read in 1 MiB chunks).

    Parameters
    ----------
    path : Path
        The file.
    """
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def sha256_json(obj) -> str:
    """Hex sha256 of a canonical JSON dump of ``obj`` (sorted keys).

    Parameters
    ----------
    obj : Any
        JSON-able object (others via ``str``).
    """
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()


_CODE_HASH = None


def code_hash() -> str:
    """Hash of the package's (and sim's) source files: any code change re-runs the stages."""
    global _CODE_HASH
    if _CODE_HASH is None:
        h = hashlib.sha256(__version__.encode())
        for d in PKG_DIRS:
            for p in sorted(d.rglob("*")):
                if p.suffix in (".py", ".json") and "__pycache__" not in p.parts:
                    h.update(str(p.relative_to(d)).encode())
                    h.update(p.read_bytes())
        _CODE_HASH = h.hexdigest()
    return _CODE_HASH
