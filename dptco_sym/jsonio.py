"""JSON output as CONTRACT.md asks: plain floats, and null (never NaN or inf) where a value is undefined."""
from __future__ import annotations

import json
import math

import numpy as np


def json_safe(obj):
    """Recursively replace NaN/inf by None and NumPy scalars/arrays by plain Python values."""
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        x = float(obj)
        return x if math.isfinite(x) else None
    return obj


def dumps(obj, indent: int = 2) -> str:
    return json.dumps(json_safe(obj), indent=indent, allow_nan=False)
