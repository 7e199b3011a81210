"""The daemon's iceoryx2 estimates in Python.

:class:`Subscriber` is uhp-daemon's own subscriber (Rust, on its own thread;
no layout is re-declared in Python): ``receive()`` returns MESSAGE_DTYPE
arrays. For code that uses the ``iceoryx2`` PyPI package directly (as
examples/python/uhp_subscriber.py does), :func:`ctypes_message` builds the
matching ctypes structure from the same Rust layout, with the ``type_name``
iceoryx2 checks.
"""
from __future__ import annotations

import ctypes
from typing import Any, Type

import numpy as np

from ._uhp import LAYOUT_VERSION, MESSAGE_DTYPE, MESSAGE_TYPE_NAME, Subscriber


def ctypes_message() -> Type[ctypes.Structure]:
    """The ctypes mirror of the Rust ``#[repr(C)] EstimateMessage``
    (fields ``header`` and ``estimate``), built from MESSAGE_DTYPE, with
    ``type_name()`` = the daemon's iceoryx2 type name."""
    base = np.ctypeslib.as_ctypes_type(MESSAGE_DTYPE)

    class EstimateMessage(base):  # type: ignore[misc, valid-type]
        @staticmethod
        def type_name() -> str:
            return MESSAGE_TYPE_NAME

    if ctypes.sizeof(EstimateMessage) != MESSAGE_DTYPE.itemsize:  # pragma: no cover - layout guard
        raise RuntimeError("ctypes layout differs from MESSAGE_DTYPE")
    return EstimateMessage


def from_ctypes(message: Any) -> np.void:
    """A ctypes EstimateMessage (e.g. an iceoryx2 payload copy) as a
    MESSAGE_DTYPE record."""
    return np.frombuffer(bytes(message), dtype=MESSAGE_DTYPE)[0]


__all__ = ["LAYOUT_VERSION", "MESSAGE_DTYPE", "MESSAGE_TYPE_NAME", "Subscriber", "ctypes_message", "from_ctypes"]
