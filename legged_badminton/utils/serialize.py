"""Configs as plain data for a run's ``params/*.yaml``: dataclasses become mappings, tuples lists, and functions or
classes (term functions, ``class_name`` callables) ``"module:qualname"`` strings, the form ``rsl_rl``'s
``resolve_callable`` reads back. The files document a run; they are not loaded to rebuild it.
"""

from __future__ import annotations

import dataclasses
import enum
import functools
import inspect
import math
from pathlib import Path

import yaml


def callable_name(obj) -> str:
    module = getattr(obj, "__module__", None) or type(obj).__module__
    qualname = getattr(obj, "__qualname__", None) or type(obj).__qualname__
    return f"{module}:{qualname}"


def to_plain(obj):
    """A YAML/JSON-safe copy of ``obj`` (dataclasses, dicts, sequences, callables, tensors, arrays, numbers)."""
    if obj is None:
        return None
    for base in (bool, int, str):  # subclasses (torch's TorchVersion, IntEnum-like flags) as their plain type
        if isinstance(obj, base) and not isinstance(obj, enum.Enum):
            return base(obj)
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else str(obj)  # JSON has no NaN/inf; keep them readable
    if isinstance(obj, enum.Enum):
        return obj.name
    if isinstance(obj, Path):
        return str(obj)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, dict):
        return {str(k): to_plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, set, frozenset)):
        return [to_plain(v) for v in obj]
    if isinstance(obj, functools.partial):
        return {"partial": callable_name(obj.func), "args": to_plain(obj.args), "keywords": to_plain(obj.keywords)}
    if inspect.isfunction(obj) or inspect.isclass(obj) or inspect.isbuiltin(obj) or inspect.ismethod(obj):
        return callable_name(obj)
    tolist = getattr(obj, "tolist", None)  # torch tensors, numpy arrays and scalars
    if callable(tolist):
        return to_plain(tolist())
    if callable(obj):  # a callable instance: name its class
        return callable_name(type(obj))
    return repr(obj)


def to_yaml(obj) -> str:
    return yaml.safe_dump(to_plain(obj), sort_keys=False, default_flow_style=None, width=120)
