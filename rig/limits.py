"""Pass/fail limits (fixtures/limits.toml): the one loader, and the one judge that compares a
run's metrics with them."""

import math
import tomllib
from pathlib import Path

import numpy as np

from rig import RigError, paths


def load_limits(path: Path = paths.LIMITS) -> dict:
    """The limits file: tables of `<metric>_min` / `<metric>_max` numbers (judge), and
    `real_fixtures.VARIATION` tables of such tables (a variation's own limits); anything else
    is named in one sentence here rather than failing in the middle of a run."""
    try:
        with open(path, "rb") as f:
            limits = tomllib.load(f)
    except FileNotFoundError:
        raise RigError(f"limits file {path} does not exist") from None
    except tomllib.TOMLDecodeError as e:
        raise RigError(f"limits file {path} is not valid TOML: {e}") from None
    def check(section: str, table) -> None:
        if not isinstance(table, dict):
            raise RigError(f"limits file {path}: section `{section}` must be a table")
        for key, value in table.items():
            if not key.endswith(("_min", "_max")):
                raise RigError(f"limits file {path}: `{section}.{key}` must end in _min or _max")
            if isinstance(value, bool) or not isinstance(value, int | float) \
                    or not math.isfinite(value):
                raise RigError(f"limits file {path}: `{section}.{key}` must be a number, got "
                               f"{value!r}")

    for section, table in limits.items():
        if section == "real_fixtures" and isinstance(table, dict):
            for variation, sections in table.items():
                if not isinstance(sections, dict):
                    raise RigError(f"limits file {path}: `real_fixtures.{variation}` must be a "
                                   "table of sections")
                for name, own in sections.items():
                    check(f"real_fixtures.{variation}.{name}", own)
        else:
            check(section, table)
    return limits


def judge(metrics: dict, limits: dict) -> list[dict]:
    """Compare metrics with limits: one item per limit that applies.

    A limit named `<metric>_max` (or `_min`) in section S applies to `metrics[S][<metric>]`, to
    every element of it when it is a list. A metric that is null does not apply.
    """
    items = []
    for section, table in limits.items():
        values = metrics.get(section) or {}
        for key, limit in table.items():
            name, bound = key.rsplit("_", 1)
            value = values.get(name)
            if value is None:
                continue
            if bound == "min":
                worst = min(value) if isinstance(value, list) else value
                margin = worst - limit
            else:
                worst = max(np.abs(value)) if isinstance(value, list) else value
                margin = limit - worst
            items.append({"item": f"{section}.{name}", "value": value, "limit": limit,
                          "bound": bound, "passed": bool(margin >= 0), "margin": float(margin)})
    return items
