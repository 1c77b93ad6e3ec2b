"""FoamFile text: OpenFOAM numbers, vectors and lists written for the case templates, and field lists
read back (``uniform`` values or ``List<scalar|vector>``). Formatting and parsing only: nothing here
runs OpenFOAM or knows a sloshing case (the way foamlib keeps FoamFile parsing and serialisation apart
from running cases)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np


def foam_number(x: Any) -> str:
    """A number as OpenFOAM reads it back exactly: ints as ints, floats by their shortest repr."""
    if isinstance(x, (bool, np.bool_)):
        raise TypeError("a boolean is not an OpenFOAM number")
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    v = float(x)
    if not math.isfinite(v):
        raise ValueError(f"non-finite number {v!r} in an OpenFOAM dictionary")
    if v == 0.0:
        return "0"
    text = repr(v)
    return text[:-2] if text.endswith(".0") else text


def foam_vector(v: Any) -> str:
    """(x y z) from 2 or 3 components (a 2-D vector gets z = 0)."""
    comps = [float(c) for c in np.asarray(v, dtype=float).ravel()]
    if len(comps) == 2:
        comps.append(0.0)
    if len(comps) != 3:
        raise ValueError(f"not a 2- or 3-vector: {v!r}")
    return "(" + " ".join(foam_number(c) for c in comps) + ")"


def foam_vector_list(vectors: np.ndarray) -> str:
    """``nonuniform List<vector> N ( ... )`` for an (N, 2|3) array, written at full precision."""
    v = np.asarray(vectors, dtype=float)
    if v.shape[1] == 2:
        v = np.column_stack([v, np.zeros(len(v))])
    body = "\n".join(f"({a:.17g} {b:.17g} {c:.17g})" for a, b, c in v)
    return f"nonuniform List<vector>\n{len(v)}\n(\n{body}\n)"


def foam_scalar_list(values: np.ndarray) -> str:
    body = "\n".join(f"{a:.17g}" for a in np.asarray(values, dtype=float))
    return f"nonuniform List<scalar>\n{len(values)}\n(\n{body}\n)"


# Our own reader, not foamlib's (1.7.10, measured on a quick spheric10 case: the mesh points
# 8.2 against 12.0 ms, a nonuniform alpha.water 0.3 against 7.2 ms, equal arrays): our templates write
# ASCII (writeFormat ascii), which is all this reads; foamlib's binary support is not needed there.
def read_foam_list(path: Path, kind: str = "scalar") -> np.ndarray:
    """The internalField (or a bare list file like polyMesh/points) of an ascii OpenFOAM file."""
    text = Path(path).read_text(encoding="utf-8", errors="replace")
    if "internalField" in text:
        body = text.split("internalField", 1)[1]
        head = body.split(";", 1)[0].strip()
        if head.startswith("uniform"):
            raise ValueError(f"{path}: internalField is uniform")
        body = body.split("(", 1)
        count = int(body[0].split()[-1])
        rest = body[1]
    else:
        # bare list after the FoamFile header: "N\n(\n(...)\n...)"
        after = text.split("}", 1)[1] if "FoamFile" in text else text
        lines = [ln for ln in after.splitlines() if ln.strip() and not ln.strip().startswith("//")]
        count = int(lines[0].strip())
        rest = "\n".join(lines[1:]).split("(", 1)[1]
    width = 3 if kind == "vector" else 1
    cleaned = rest.replace("(", " ").replace(")", " ")
    values = np.array(cleaned.split()[: count * width], dtype=float)
    if len(values) != count * width:
        raise ValueError(f"{path}: expected {count} {kind}s, found {len(values) // width}")
    return values.reshape(count, width) if width > 1 else values
