"""One way to declare pytree containers across the package: frozen dataclasses registered with
`jax.tree_util.register_dataclass`.  Fields marked ``static()`` are part of the tree structure
(hashable Python values that fix shapes or control flow); every other field is a leaf."""

from __future__ import annotations

import dataclasses

import jax


def static(**kwargs):
    """A dataclass field that is static (aux data) in the pytree: changing it recompiles."""
    return dataclasses.field(metadata={"static": True}, **kwargs)


def pytree(cls):
    """Decorator: a frozen dataclass registered as a JAX pytree."""
    cls = dataclasses.dataclass(frozen=True)(cls)
    fields = dataclasses.fields(cls)
    meta = [f.name for f in fields if f.metadata.get("static", False)]
    data = [f.name for f in fields if not f.metadata.get("static", False)]
    return jax.tree_util.register_dataclass(cls, data_fields=data, meta_fields=meta)
