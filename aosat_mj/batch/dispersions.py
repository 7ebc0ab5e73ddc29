"""A sweep's dispersions: the distribution tables, checked, and one run's draws.

A dispersion is a table ``{ dist = "...", ... }`` (normal, uniform, lognormal, truncnormal,
integers, choice), or ``{ components = [...] }`` with one table per component of a
vector field; the format is ``aosat_mj.batch.sweep``'s module docstring. Each run draws
from its own generator (``sweep._dispersion_rng``), so that a run's inputs do not depend
on how many other runs there are.
"""

from __future__ import annotations

import math
import warnings
from typing import Any, Mapping

import numpy as np

from aosat_mj import limits
from aosat_mj.errors import ConfigError
from aosat_mj.errors import require as _require

_DIST_PARAMS = {  # dist -> (required, optional)
    "normal": ({"mean", "sigma"}, set()),
    "uniform": ({"low", "high"}, set()),
    "lognormal": ({"mean", "sigma"}, set()),
    "truncnormal": ({"mean", "sigma", "low", "high"}, set()),
    "integers": ({"low", "high"}, set()),
    "choice": ({"values"}, {"weights"}),
}


def is_number(value: Any) -> bool:
    """A real number that is not a bool."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def is_int64(value: Any) -> bool:
    """An integer within the 64-bit range the tables allow (not a bool)."""
    return isinstance(value, int) and not isinstance(value, bool) and abs(value) <= limits.INT_ABS_MAX


def is_dist(value: Any) -> bool:
    return isinstance(value, Mapping) and ("dist" in value or "components" in value)


def _check_dist(d: Any, name: str, default: Any, component: bool = False) -> dict:
    """Validate one distribution table for a field whose default is ``default``; normalised copy."""
    _require(isinstance(d, Mapping) and "dist" in d, name, d,
             'a table with dist = "normal", "uniform", "lognormal", "truncnormal", "integers" or "choice"')
    kind = d["dist"]
    _require(isinstance(kind, str) and kind in _DIST_PARAMS, f"{name}.dist", kind,
             " or ".join(map(repr, _DIST_PARAMS)))
    required, optional = _DIST_PARAMS[kind]
    for p in sorted(set(d) - {"dist"} - required - optional):
        raise ConfigError(f"unknown parameter {name}.{p}: a {kind!r} distribution takes "
                          + ", ".join(sorted(required | optional)))
    for p in sorted(required - set(d)):
        raise ConfigError(f"{name}.{p} is missing: a {kind!r} distribution takes "
                          + ", ".join(sorted(required | optional)))
    vector = isinstance(default, tuple) and not component
    scalar_kind = ("bool" if isinstance(default, bool) else "int" if isinstance(default, int)
                   else "str" if isinstance(default, str) else "real")
    if vector or component:
        scalar_kind = "real"
    allowed = {"real": set(_DIST_PARAMS), "int": {"integers", "choice"}}.get(scalar_kind, {"choice"})
    if kind not in allowed:
        what = {"int": "an integer", "bool": "a boolean", "str": "a string"}[scalar_kind]
        raise ConfigError(f"{name}.dist = {kind!r} is not allowed for {what} field: expected "
                          + " or ".join(repr(k) for k in _DIST_PARAMS if k in allowed))
    out = {"dist": kind}
    if kind == "choice":
        values = d["values"]
        _require(isinstance(values, list) and len(values) > 0, f"{name}.values", values, "a non-empty list")
        if vector and any(isinstance(v, list) for v in values):
            ok = all(isinstance(v, list) and len(v) == len(default) and all(map(is_number, v)) for v in values)
            _require(ok, f"{name}.values", values, f"numbers, or lists of {len(default)} numbers")
        out["values"] = list(values)
        if "weights" in d:
            w = d["weights"]
            ok = (isinstance(w, list) and len(w) == len(values) and all(map(limits.is_number, w))
                  and all(x >= 0 for x in w) and 0 < sum(w) < math.inf)
            _require(ok, f"{name}.weights", w, f"{len(values)} numbers >= 0 with a sum > 0")
            out["weights"] = [float(x) for x in w]
        return out
    for p in sorted(required):
        v = d[p]
        if kind == "integers":
            _require(is_int64(v), f"{name}.{p}", v, "an integer (64-bit)")
        else:
            _require(limits.is_number(v), f"{name}.{p}", v, "a finite number")
        out[p] = v if kind == "integers" else float(v)
    if "sigma" in out:
        _require(out["sigma"] >= 0, f"{name}.sigma", d["sigma"], "a number >= 0")
    if "low" in out:
        _require(out["low"] <= out["high"], f"{name}.low", d["low"], f"a number <= high = {d['high']!r}")
        _require(kind == "integers" or math.isfinite(out["high"] - out["low"]), f"{name}.high", d["high"],
                 "a number within a finite range of low")
    return out


def check_dispersion(key: str, spec: Any, default: Any) -> dict:
    name = f"dispersions.{key}"
    if isinstance(spec, Mapping) and "components" in spec:
        _require(isinstance(default, tuple), f"{name}.components", spec["components"],
                 "a single distribution: the field is not a vector")
        extra = sorted(set(spec) - {"components"})
        if extra:
            raise ConfigError(f"unknown parameter {name}.{extra[0]}: give components alone")
        comps = spec["components"]
        _require(isinstance(comps, list) and len(comps) == len(default), f"{name}.components", comps,
                 f"a list of {len(default)} distributions or numbers, one per component")
        out = []
        for j, c in enumerate(comps):
            if is_number(c):
                out.append(float(c))
            else:
                out.append(_check_dist(c, f"{name}.components[{j}]", default, component=True))
        return {"components": out}
    return _check_dist(spec, name, default)


def _draw(d: Mapping, rng: np.random.Generator) -> Any:
    """One value from a checked distribution ``d``."""
    kind = d["dist"]
    if kind == "normal":
        return float(rng.normal(d["mean"], d["sigma"]))
    if kind == "uniform":
        return float(rng.uniform(d["low"], d["high"]))
    if kind == "lognormal":
        return float(rng.lognormal(d["mean"], d["sigma"]))
    if kind == "integers":
        return int(rng.integers(d["low"], d["high"], endpoint=True))
    if kind == "truncnormal":
        u = float(rng.random())  # one uniform whatever the parameters: a fixed stream
        low, high, mean, sigma = d["low"], d["high"], d["mean"], d["sigma"]
        if sigma == 0 or low == high:
            return float(min(max(mean, low), high))
        from scipy.stats import truncnorm

        return float(truncnorm.ppf(u, (low - mean) / sigma, (high - mean) / sigma, loc=mean, scale=sigma))
    # choice
    values = d["values"]
    weights = d.get("weights")
    p = None if weights is None else np.asarray(weights) / math.fsum(weights)
    return values[int(rng.choice(len(values), p=p))]


def _sample(spec: Mapping, default: Any, rng: np.random.Generator) -> Any:
    """The dispersed value of one key: a scalar, or a list for a vector field."""
    if "components" in spec:
        return [c if isinstance(c, float) else _draw(c, rng) for c in spec["components"]]
    if isinstance(default, tuple):
        if spec["dist"] == "choice" and isinstance(spec["values"][0], list):
            return [float(x) for x in _draw(spec, rng)]
        return [_draw(spec, rng) for _ in default]
    return _draw(spec, rng)


def sample_checked(key: str, spec: Mapping, default: Any, rng: np.random.Generator, run: int) -> Any:
    """``_sample``, refusing a draw that is not a finite number (a lognormal with a large mean
    overflows to inf), with the run and the key, before any run flies."""
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # scipy's truncnorm warns on extreme tails; the value is checked
        value = _sample(spec, default, rng)
    for x in value if isinstance(value, list) else [value]:
        if isinstance(x, float) and not math.isfinite(x):
            raise ConfigError(f"dispersions.{key}: run {run} drew {value!r}, which is not allowed: expected "
                              "finite numbers (narrow the distribution)")
    return value
