"""Typed TOML settings for the reconstruction, loaded once at the edge (CLI or batch)."""

from __future__ import annotations

import os
from dataclasses import fields
from pathlib import Path

from calibration.io import read_toml
from hullrec.config import ReconstructionConfig

from .errors import InputError

__all__ = ["read_config"]


def read_config(path: str | os.PathLike | None) -> ReconstructionConfig:
    """Read ``[reconstruction]`` settings from a TOML file (defaults when ``path`` is None).

    The file may hold the keys at top level or under a ``[reconstruction]`` table; unknown
    keys and wrong types are errors that name the file and the key.
    """
    if path is None:
        return ReconstructionConfig()
    path = Path(path)
    doc = read_toml(path, InputError, "settings file")
    known = {f.name: f for f in fields(ReconstructionConfig)}
    if "reconstruction" in doc:
        beside = sorted(set(doc) - {"reconstruction"})
        if beside:  # keys at top level beside the table would be silently dropped
            raise InputError(f"{path}: {', '.join(beside)} outside the [reconstruction] table "
                             "(put every setting in it)")
        doc = doc["reconstruction"]
        if not isinstance(doc, dict):
            raise InputError(f"{path}: reconstruction must be a table ([reconstruction])")
    unknown = sorted(set(doc) - set(known))
    if unknown:
        raise InputError(f"{path}: unknown setting(s) {', '.join(unknown)} "
                         f"(known: {', '.join(known)})")
    values = {}
    for k, v in doc.items():
        want = int if known[k].type == "int" else float
        if isinstance(v, bool) or not isinstance(v, int | float) or \
                (want is int and not isinstance(v, int)):
            raise InputError(f"{path}: {k} must be {'an integer' if want is int else 'a number'}"
                             f", got {v!r}")
        values[k] = want(v)
    try:
        return ReconstructionConfig(**values)
    except ValueError as exc:
        raise InputError(f"{path}: {exc}") from None
