"""The model registry: a config names a model, the registry builds it (no if/elif chains).

Each model family registers a ``(model class, config dataclass)`` pair under a name with
:func:`register_model`; :func:`build_model` validates the config fields against the dataclass.
"""

from __future__ import annotations

import dataclasses
import difflib
from collections.abc import Callable, Mapping
from typing import Any

from torch import nn

_REGISTRY: dict[str, tuple[type[nn.Module], type]] = {}


def register_model(name: str, config_cls: type) -> Callable[[type[nn.Module]], type[nn.Module]]:
    """Class decorator: ``@register_model("spaformer", SPAFormerConfig)``."""

    def wrap(cls: type[nn.Module]) -> type[nn.Module]:
        if name in _REGISTRY and _REGISTRY[name][0] is not cls:
            raise ValueError(f"model name {name!r} is registered twice")
        _REGISTRY[name] = (cls, config_cls)
        return cls

    return wrap


def _ensure_builtin_models() -> None:
    # Importing the model modules runs their @register_model decorators.
    import spaformer.models.baselines  # noqa: F401
    import spaformer.models.order_predictor  # noqa: F401
    import spaformer.models.spaformer  # noqa: F401


def available_models() -> list[str]:
    _ensure_builtin_models()
    return sorted(_REGISTRY)


def model_config_class(name: str) -> type:
    _ensure_builtin_models()
    if name not in _REGISTRY:
        close = difflib.get_close_matches(name, _REGISTRY, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ValueError(f"unknown model {name!r}{hint}; available: {', '.join(sorted(_REGISTRY))}")
    return _REGISTRY[name][1]


def make_model_config(name: str, fields: Mapping[str, Any]) -> Any:
    """The config dataclass of model ``name`` from a mapping; unknown fields are an error."""
    cls = model_config_class(name)
    known = {f.name for f in dataclasses.fields(cls)}
    for key in fields:
        if key not in known:
            close = difflib.get_close_matches(key, known, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ValueError(f"model {name!r} has no option {key!r}{hint}")
    return cls(**fields)


def build_model(name: str, config: Any) -> nn.Module:
    cls = model_config_class(name) and _REGISTRY[name][0]
    return cls(config)
