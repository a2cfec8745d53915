"""JSON values: strict (finite) JSON and the ``default`` of :func:`json.dumps` for viscoarm's
values."""
from __future__ import annotations

import math
from pathlib import Path


def finite(obj):
    """``obj`` with every non-finite float replaced by None (strict JSON); tuples and numpy
    arrays become lists, numpy scalars Python numbers, dict keys strings."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite(v) for v in obj]
    import numpy as np
    if isinstance(obj, np.generic):
        return finite(obj.item())
    if isinstance(obj, np.ndarray):
        return finite(obj.tolist())
    return obj


def jsonable(o):
    """The ``default`` of :func:`json.dumps` for viscoarm's values: numpy arrays become lists,
    numpy scalars Python numbers, paths strings, dataclasses dicts; anything else is a
    TypeError naming its type."""
    import dataclasses

    import numpy as np
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    if dataclasses.is_dataclass(o) and not isinstance(o, type):
        return dataclasses.asdict(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
