"""Helpers for the record arrays (SAMPLE_DTYPE, ESTIMATE_DTYPE, TRUTH_DTYPE)."""
from __future__ import annotations

from typing import Any, Dict, List

import numpy as np

from . import _uhp

#: Flag name -> bit of ``Estimate.flags`` (uhp_dyn::Flags): the single bits
#: of ``FLAG_NAMES`` (SLACK_A..SLACK_D are the per-spring slack bits) and
#: UNTRUSTED, the mask of the flags that make an estimate unfit for control.
FLAGS: Dict[str, int] = {**_uhp.FLAG_NAMES, "UNTRUSTED": _uhp.FLAG_UNTRUSTED}

_SINGLE_BITS = dict(_uhp.FLAG_NAMES)


def flag_names(flags: int) -> List[str]:
    """The names of the bits set in one ``flags`` value, lowest bit first."""
    flags = int(flags)
    return [k for k, v in sorted(_SINGLE_BITS.items(), key=lambda kv: kv[1]) if flags & v]


def to_dataframe(records: np.ndarray, index: str | None = "t") -> Any:
    """A structured array as a pandas DataFrame, one column per scalar.

    Sub-array fields are split into ``name[0]``, ``name[1]``, ...; ``index``
    (default ``"t"``) becomes the index (None keeps a range index). Needs
    pandas (``pip install uhp-py[pandas]``).
    """
    try:
        import pandas as pd
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError("to_dataframe needs pandas: pip install pandas") from e
    if records.dtype.names is None:
        raise ValueError("to_dataframe: expected a structured array (e.g. of uhp.ESTIMATE_DTYPE)")
    cols: Dict[str, np.ndarray] = {}
    for name in records.dtype.names:
        v = np.asarray(records[name])
        if v.ndim == 1:
            cols[name] = v
        else:
            flat = v.reshape(len(v), -1)
            for k in range(flat.shape[1]):
                cols[f"{name}[{k}]"] = flat[:, k]
    df = pd.DataFrame(cols)
    if index is not None:
        df = df.set_index(index)
    return df
