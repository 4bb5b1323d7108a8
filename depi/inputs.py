"""PLACEHOLDER (replaced by the helper's module)."""
import numpy as np


def generate(spec, t, name):
    return np.full(len(t), float(spec["value"]))
