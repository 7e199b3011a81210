"""Daemon MCAP logs in numpy (or pandas) with one call: :func:`read_mcap`."""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any, List, Union

import numpy as np

from . import _uhp
from .records import to_dataframe


@dataclass
class McapLog:
    """What a daemon log holds.

    * ``messages``: MESSAGE_DTYPE array, one per cycle (``messages["header"]``
      and ``messages["estimate"]``, exactly what was published);
    * ``frames``: CAN_FRAME_DTYPE array, every raw frame (replayable);
    * ``diagnostics``: the number of diagnostics records;
    * ``problems``: why reading stopped early (a file cut by SIGKILL is read
      up to its last flushed chunk), empty for a complete log.
    """

    messages: np.ndarray
    frames: np.ndarray
    diagnostics: int
    problems: List[str] = field(default_factory=list)

    @property
    def estimates(self) -> np.ndarray:
        """The estimates, an ESTIMATE_DTYPE array (a view of ``messages``)."""
        return self.messages["estimate"]

    @property
    def headers(self) -> np.ndarray:
        """The cycle headers, a HEADER_DTYPE array (a view of ``messages``)."""
        return self.messages["header"]

    def to_dataframe(self) -> Any:
        """Estimates and cycle headers as one pandas DataFrame indexed by t."""
        import pandas as pd

        est = to_dataframe(np.ascontiguousarray(self.estimates), index=None)
        hdr = to_dataframe(np.ascontiguousarray(self.headers), index=None)
        return pd.concat([hdr, est], axis=1).set_index("t")


def read_mcap(path: Union[str, "os.PathLike[str]"], dataframe: bool = False) -> Any:
    """Read a daemon MCAP log (a file, or a directory of ``*.mcap`` files in
    name order) into numpy arrays: an :class:`McapLog`; with
    ``dataframe=True`` the estimates and headers as a pandas DataFrame.

    The reading is uhp-daemon's own (Rust, GIL released).
    """
    messages, frames, diagnostics, problems = _uhp.read_mcap_arrays(os.fspath(path))
    log = McapLog(messages, frames, diagnostics, list(problems))
    return log.to_dataframe() if dataframe else log


__all__ = ["McapLog", "read_mcap"]
