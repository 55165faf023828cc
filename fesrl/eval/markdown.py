"""Markdown number formatting shared by ``fesrl report``'s sections: 3 significant digits, p values, mean +- std."""

from __future__ import annotations

import math
import re
from collections.abc import Sequence

from fesrl.eval.stats import mean_std

__all__ = ["fmt", "fmt_mean_std", "fmt_p", "safe_name"]


def fmt(value: float | None) -> str:
    """A number in 3 significant digits (integers beyond 1000 in full), ``n/a`` for None or NaN."""
    if value is None or not math.isfinite(value):
        return "n/a" if value is None or math.isnan(value) else str(value)
    return f"{value:.0f}" if abs(value) >= 1000 else f"{value:.3g}"


def fmt_p(p: float) -> str:
    """A p value, ``n/a`` when undefined."""
    return "n/a" if math.isnan(p) else ("<1e-4" if p < 1e-4 else f"{p:.3g}")


def fmt_mean_std(values: Sequence[float], unit: str = "", with_n: bool = True) -> str:
    """``mean +- std unit (n=k)``; the std is left out for a single value, everything for none."""
    if not values:
        return "n/a"
    mean, std = mean_std(values)
    text = fmt(mean) if len(values) < 2 else f"{fmt(mean)} +- {fmt(std)}"
    return text + (f" {unit}" if unit else "") + (f" (n={len(values)})" if with_n else "")


def safe_name(text: str) -> str:
    """``text`` with every character outside ``[A-Za-z0-9_.-]`` replaced by ``_`` (file names)."""
    return re.sub(r"[^A-Za-z0-9_.-]", "_", text)
