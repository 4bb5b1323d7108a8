"""Shipped models. Importing this package registers them; add a model in one file like
``lorenz96.py`` and import it here (or from your own code) to register it."""

from depi.models import linear, lorenz96
from depi.models.base import Model, get_model, register

__all__ = ["Model", "get_model", "register", "linear", "lorenz96"]
