"""The payload's field tables as uhp-py exposes them (uhp.HEADER_FIELDS,
uhp.ESTIMATE_FIELDS, uhp.FLAG_NAMES, built from the Rust structs) against
what is derived from them (the dtypes, uhp.FLAGS) and what is written by
hand (the ctypes structures of examples/python/uhp_subscriber.py)."""
from __future__ import annotations

import ctypes
import importlib.util
import pathlib

import numpy as np

import uhp

ROOT = pathlib.Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "python" / "uhp_subscriber.py"

CTYPE_NAMES = {
    ctypes.c_double: "float64",
    ctypes.c_uint64: "uint64",
    ctypes.c_uint32: "uint32",
    ctypes.c_int32: "int32",
}


def _example():
    spec = importlib.util.spec_from_file_location("uhp_subscriber", EXAMPLE)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _ctypes_fields(structure, prefix="", base=0):
    """(name, offset, type, count, size) of every leaf field, nested structures flattened."""
    out = []
    for name, ctype in structure._fields_:
        desc = getattr(structure, name)
        if issubclass(ctype, ctypes.Structure):
            out += _ctypes_fields(ctype, f"{prefix}{name}.", base + desc.offset)
            continue
        count = getattr(ctype, "_length_", 1)
        elem = getattr(ctype, "_type_", ctype) if issubclass(ctype, ctypes.Array) else ctype
        out.append((prefix + name, base + desc.offset, CTYPE_NAMES.get(elem, repr(elem)), count, desc.size))
    return out


def _message_fields():
    """The same for the Rust message: the header's and the estimate's tables."""
    out = []
    for part, table in (("header", uhp.HEADER_FIELDS), ("estimate", uhp.ESTIMATE_FIELDS)):
        base = uhp.MESSAGE_DTYPE.fields[part][1]
        for name, offset, typ, count, _unit in table:
            out.append((f"{part}.{name}", base + offset, typ, count, count * np.dtype(typ).itemsize))
    return out


def test_the_subscriber_example_mirrors_the_payload_field_for_field():
    mod = _example()
    got = _ctypes_fields(mod.EstimateMessage)
    want = _message_fields()
    for i, w in enumerate(want):
        assert i < len(got), f"uhp_subscriber.py: missing {w}"
        assert got[i] == w, f"uhp_subscriber.py field {i}: {got[i]}, the payload has {w}"
    assert len(got) == len(want), f"uhp_subscriber.py: extra fields {got[len(want):]}"
    assert ctypes.sizeof(mod.EstimateMessage) == uhp.MESSAGE_DTYPE.itemsize
    assert ctypes.alignment(mod.EstimateMessage) == 8  # align_of::<EstimateMessage>()
    assert mod.EstimateMessage.type_name() == uhp._uhp.MESSAGE_TYPE_NAME
    assert mod.LAYOUT_VERSION == uhp._uhp.LAYOUT_VERSION


def test_the_dtypes_are_the_tables():
    for dtype, table in ((uhp.HEADER_DTYPE, uhp.HEADER_FIELDS), (uhp.ESTIMATE_DTYPE, uhp.ESTIMATE_FIELDS)):
        assert dtype.names == tuple(f[0] for f in table)
        end = 0
        for name, offset, typ, count, unit in table:
            sub, off = dtype.fields[name][:2]
            assert off == offset == end, name
            assert sub.base == np.dtype(typ) and sub.shape == (() if count == 1 else (count,)), name
            assert isinstance(unit, str)
            end = offset + sub.itemsize
        assert end == dtype.itemsize, "no padding"
    assert uhp.MESSAGE_DTYPE.itemsize == uhp.HEADER_DTYPE.itemsize + uhp.ESTIMATE_DTYPE.itemsize
    units = {f[0]: f[4] for f in uhp.ESTIMATE_FIELDS}
    assert units["t"] == "s" and units["x_cn"] == "m" and units["tau_c"] == "N m" and units["flags"] == ""
    # The message layout listing (what `uhp-daemon layout` prints) is the same tables.
    assert [(n, c, k, o) for n, o, c, k, _ in _message_fields()] == [tuple(r) for r in uhp._uhp.message_layout()]


def test_flag_names_are_the_flags():
    assert uhp.FLAG_NAMES == {k: v for k, v in uhp.FLAGS.items() if k != "UNTRUSTED"}
    bits = list(uhp.FLAG_NAMES.values())
    assert all(b > 0 and b & (b - 1) == 0 for b in bits) and len(set(bits)) == len(bits)
    assert bits == sorted(bits)
    for name, bit in uhp.FLAGS.items():
        assert getattr(uhp._uhp, f"FLAG_{name}") == bit, name
    assert {n[len("FLAG_"):] for n in dir(uhp._uhp) if n.startswith("FLAG_")} - {"NAMES"} == set(uhp.FLAGS)
    assert uhp.FLAGS["UNTRUSTED"] & uhp.FLAGS["OUT_OF_WORKSPACE"] and not uhp.FLAGS["UNTRUSTED"] & uhp.FLAGS["WARMING_UP"]
