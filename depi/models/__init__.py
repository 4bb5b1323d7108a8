"""Shipped models. Importing this package registers them; add a model in one file like
``lorenz96.py`` and import it here (or give a config ``model.file``: :mod:`depi.models.userfile`)."""

from depi.models import linear, lorenz96, nakl
from depi.models.base import _REGISTRY, Model, register

__all__ = ["Model", "get_model", "known_models", "linear", "lorenz96", "nakl", "register"]


def get_model(name: str) -> Model:
    """The registered model called ``name``; ``ValueError`` naming the choices if none."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise ValueError(f"model: unknown model {name!r}; known: {known_models()}") from None


def known_models() -> list[str]:
    """The names of the registered models, sorted."""
    return sorted(_REGISTRY)
