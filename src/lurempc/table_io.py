r"""Versioned JSON files of look-up tables (Algorithm 1), re-verified on load.

A file is self-contained: it embeds the plant and the constraints the table was
certified for, so that :func:`load_table` can check every entry again. A table that
does not pass (a corrupted or hand-edited number, a wrong shape, an unknown version) is
rejected with :class:`~lurempc.errors.TableFormatError` and never returned.

Format, version 1 (UTF-8 JSON; numbers are written with Python's round-trip ``repr``,
so saving and loading reproduces every float exactly; NaN and infinities are invalid)::

    {
      "format": "lurempc.lookup_table",
      "version": 1,
      "n_states": n, "n_inputs": m, "n_nonlinearities": p, "n_ellipsoids": N,
      "system": {"A": [[n×n]], "B": [[n×m]], "G": [[n×p]], "H": [[p×n]], "beta": [p]},
      "constraints": {"C": [[r×n]], "D": [[r×m]]},     # rows c_iᵀx + d_iᵀu ≤ 1
      "tau": τ, "Q": [[n×n]], "R": [[m×m]], "alpha_max": float or null,
      "entries": [                                     # j = 0..N−1, in order
        {"j": 0, "alpha": α_0, "P": [[n×n]], "K": [[m×n]], "point": null},
        {"j": 1, "alpha": α_1, "P": [[n×n]], "K": [[m×n]], "point": [n]},   # x_1 ∈ E_1
        ...
      ],
      "margins": [{...}, ...]                         # informational, recomputed on load
    }

E_j = {x : xᵀP_jx ≤ α_j}, u = K_j x (the paper's sign). X_j = α_j P_j⁻¹ is not stored:
it is recomputed from P_j and α_j, so the LMIs are checked on the very numbers the
online look-up uses.
"""

from __future__ import annotations

import json
import math
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np

from ._validation import as_matrix, as_vector
from .constraints import Constraints
from .design.offline import LookupTable
from .errors import ArgumentError, LurempcError, TableFormatError
from .system import LureSystem

__all__ = ["save_table", "load_table", "table_to_dict", "table_from_dict", "FORMAT", "VERSION"]

FORMAT = "lurempc.lookup_table"
VERSION = 1


def _num(x: Any) -> float:
    v = float(x)
    if not math.isfinite(v):
        raise ArgumentError(f"cannot store the non-finite number {v}")
    return v


def _list(a: Any) -> Any:
    return np.asarray(a, dtype=float).tolist()


def table_to_dict(table: LookupTable) -> dict[str, Any]:
    """The version-1 JSON document of ``table`` as a dict (see the module docstring)."""
    s, c = table.system, table.constraints
    entries = []
    for j in range(table.n_ellipsoids):
        entries.append({
            "j": j,
            "alpha": _num(table.alpha[j]),
            "P": _list(table.P[j]),
            "K": _list(table.K[j]),
            "point": None if j == 0 else _list(table.points[j - 1]),
        })
    return {
        "format": FORMAT,
        "version": VERSION,
        "n_states": s.n, "n_inputs": s.m, "n_nonlinearities": s.p, "n_ellipsoids": table.n_ellipsoids,
        "system": {"A": _list(s.A), "B": _list(s.B), "G": _list(s.G), "H": _list(s.H), "beta": _list(s.beta)},
        "constraints": {"C": _list(c.C), "D": _list(c.D)},
        "tau": _num(table.tau), "Q": _list(table.Q), "R": _list(table.R),
        "alpha_max": None if table.alpha_max is None else _num(table.alpha_max),
        "entries": entries,
        "margins": table.margins,
    }


def save_table(table: LookupTable, path: str | PathLike[str]) -> Path:
    """Write ``table`` to ``path`` as version-1 JSON (see the module docstring).

    Returns
    -------
    Path
        The path written.
    """
    p = Path(path)
    text = json.dumps(table_to_dict(table), indent=1, allow_nan=False)
    p.write_text(text + "\n", encoding="utf-8")
    return p


def _reject_constant(name: str) -> float:
    raise ArgumentError(f"invalid number {name} (NaN and infinities are not allowed)")


def _get(doc: dict[str, Any], key: str, where: str = "the table", *, numeric: bool = True) -> Any:
    """``doc[key]``; with ``numeric`` its leaves must be JSON numbers (no strings, booleans)."""
    if not isinstance(doc, dict) or key not in doc:
        raise TableFormatError(
            f"{where} has no field {key!r}; it is not a lurempc look-up table (version {VERSION})"
        )
    value = doc[key]
    if numeric and not _all_numbers(value):
        raise TableFormatError(f"{where}: field {key!r} must hold numbers only, got {value!r:.80}")
    return value


def _all_numbers(value: Any) -> bool:
    if isinstance(value, list):
        return all(_all_numbers(v) for v in value)
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def table_from_dict(doc: Any) -> LookupTable:
    """Rebuild and re-verify a table from its JSON document (a dict).

    Raises
    ------
    TableFormatError
        Malformed document, unknown format or version, shapes that do not fit, or an
        entry that fails verification (the message names it).
    """
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise TableFormatError(f"not a lurempc look-up table: the field 'format' must be {FORMAT!r}")
    version = doc.get("version")
    if version != VERSION:
        raise TableFormatError(
            f"unsupported table version {version!r}; this lurempc reads version {VERSION}. "
            "Re-create the table with design_offline_table and save it again."
        )
    try:
        sys_doc = _get(doc, "system", numeric=False)
        con_doc = _get(doc, "constraints", numeric=False)
        system = LureSystem(*(_get(sys_doc, k, "'system'") for k in ("A", "B", "G", "H", "beta")))
        constraints = Constraints(_get(con_doc, "C", "'constraints'"), _get(con_doc, "D", "'constraints'"))
        n, m, p = system.n, system.m, system.p
        declared = tuple(_get(doc, k) for k in ("n_states", "n_inputs", "n_nonlinearities"))
        if declared != (n, m, p):
            raise TableFormatError(
                f"declared sizes (n, m, p) = {declared} do not match the system's {(n, m, p)}"
            )
        entries = _get(doc, "entries", numeric=False)
        if not isinstance(entries, list) or not entries:
            raise TableFormatError("'entries' must be a non-empty list")
        N = len(entries)
        if _get(doc, "n_ellipsoids") != N:
            raise TableFormatError(f"'n_ellipsoids' is {doc['n_ellipsoids']!r} but there are {N} entries")
        P, K, alpha, points = [], [], [], []
        for j, e in enumerate(entries):
            where = f"entry {j}"
            if _get(e, "j", where) != j:
                raise TableFormatError(f"{where} has j = {e['j']!r}; entries must be in order j = 0..N-1")
            alpha.append(float(as_vector(f"{where}: alpha", [_get(e, "alpha", where)], 1)[0]))
            P.append(as_matrix(f"{where}: P", _get(e, "P", where), (n, n)))
            K.append(as_matrix(f"{where}: K", _get(e, "K", where), (m, n)))
            pt = _get(e, "point", where, numeric=False)
            if j == 0:
                if pt is not None:
                    raise TableFormatError("entry 0 (the outer ellipsoid E_0) must have point null")
            else:
                if not _all_numbers(pt):
                    raise TableFormatError(f"{where}: 'point' must be a list of n = {n} numbers")
                points.append(as_vector(f"{where}: point", pt, n))
        alpha_max = doc.get("alpha_max")
        if alpha_max is not None and not _all_numbers(alpha_max):
            raise TableFormatError(f"'alpha_max' must be a number or null, got {alpha_max!r}")
        return LookupTable(
            system, constraints, P=np.array(P), K=np.array(K), alpha=np.array(alpha),
            points=np.array(points).reshape(N - 1, n), tau=_get(doc, "tau"),
            Q=_get(doc, "Q"), R=_get(doc, "R"), alpha_max=alpha_max,
        )
    except TableFormatError:
        raise
    except (LurempcError, ValueError, TypeError) as exc:
        raise TableFormatError(f"invalid look-up table: {exc}") from exc


def load_table(path: str | PathLike[str], *, system: LureSystem | None = None,
               constraints: Constraints | None = None) -> LookupTable:
    """Read a table written by :func:`save_table` and verify every entry again.

    Parameters
    ----------
    path : str or path-like
    system, constraints : optional
        The plant and constraints the table is meant for. If given, they must equal the
        ones stored in the file (to 1e-12 relative): a table certified for another
        plant is rejected.

    Raises
    ------
    TableFormatError
        If the file is not valid JSON, not a version-1 table, has wrong shapes, or an
        entry fails re-verification (its LMI (26), a constraint row, x_j ∈ E_j, or the
        nesting E_j ⊆ E_{j−1}); the message names the entry.
    FileNotFoundError
        If the file does not exist.
    """
    text = Path(path).read_text(encoding="utf-8")
    try:
        doc = json.loads(text, parse_constant=_reject_constant)
    except ValueError as exc:  # json.JSONDecodeError is a ValueError
        raise TableFormatError(f"{path}: not a valid JSON look-up table: {exc}") from exc
    try:
        table = table_from_dict(doc)
    except TableFormatError as exc:
        raise TableFormatError(f"{path}: {exc}") from exc
    _check_same_plant(path, table, system, constraints)
    return table


def _check_same_plant(path: str | PathLike[str], table: LookupTable, system: LureSystem | None,
                      constraints: Constraints | None) -> None:
    pairs: list[tuple[str, np.ndarray, np.ndarray]] = []
    if system is not None:
        pairs += [(name, getattr(system, name), getattr(table.system, name)) for name in ("A", "B", "G", "H", "beta")]
    if constraints is not None:
        pairs += [(name, getattr(constraints, name), getattr(table.constraints, name)) for name in ("C", "D")]
    for name, given, stored in pairs:
        if given.shape != stored.shape or not np.allclose(given, stored, rtol=1e-12, atol=1e-14):
            raise TableFormatError(
                f"{path}: the table was certified for another plant ({name} differs from the one given)"
            )
