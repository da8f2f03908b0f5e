"""`mrseat tune robust`: NSGA-II (pymoo) over firmware parameters, each candidate scored by an envelope run.

Every candidate runs the same drops (the envelope's first N samples, same inputs and noise: common random
numbers, so two candidates differ only by their parameters), all candidates of a generation in one batch on the
one executor. Objectives, each over the candidate's drops, all minimised:
  worst_lumbar_N        the highest lumbar peak load of any drop, N (0 when the body has no spine: rigid payload)
  worst_pelvis_g        the highest pelvis peak acceleration of any drop, g
  p_end_stop            the share of drops that strike the end stop; a drop that failed counts as a strike
  mean_stroke_margin_m  the mean over drops of (usable stroke - peak stroke), m; maximised (minimised negated)
The current parameters (params.toml defaults, as the scenario's profile and the envelope's [set] change them) are
always a candidate, so the Pareto set is never worse on every objective than today. The chosen point: among
the Pareto points with the lowest P(end-stop impact), the one nearest the ideal point in objectives scaled to
[0, 1] over the Pareto set (Euclidean; ties to the lower index).
The TTC table itself (config/controller/ttc/, solved by `mrseat tune ttc-table`) is tuned through TTC_SCALE, the
scale of its current (controllers ttc, ttc-rc, ttc-cc); for controller ttc-closed, TTC_MIN_LEFT_M (the
remaining-stroke floor of its stopping force) in its place.
"""
from __future__ import annotations

import difflib
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from ..batch import executor
from ..config import config_dir, load_named
from ..paramschema import load_params
from ..tomledit import set_keys
from .drop import snapshot
from .run import drop_specs, execute_on
from .spec import Envelope

# the search box of each tuned parameter (inside its params.toml range): a few times around today's values
SEARCH = {"FF_G1": (0.0, 5.0), "FF_G2": (0.0, 200.0), "CUR_KP": (0.05, 5.0), "CUR_KI": (0.0, 2000.0),
          "IMP_ACCEL_MS2": (14.7, 98.1), "TTC_MIN_LEFT_M": (0.001, 0.03), "TTC_SCALE": (0.9, 1.2)}
OBJECTIVES = ("worst_lumbar_N", "worst_pelvis_g", "p_end_stop", "mean_stroke_margin_m")
FAILED = 1e9  # an objective value no real candidate reaches: a candidate none of whose drops ran
DEFAULT_SAMPLES = 16


def tuned_names(env: Envelope) -> list[str]:
    names = ["FF_G1", "FF_G2", "CUR_KP", "CUR_KI", "IMP_ACCEL_MS2"]
    if env.controller == "ttc-closed":
        names.append("TTC_MIN_LEFT_M")
    elif env.controller in ("ttc", "ttc-rc", "ttc-cc"):
        names.append("TTC_SCALE")
    return names


def baseline(env: Envelope, names: list[str], config: Path | None) -> dict[str, float]:
    """Today's values: params.toml defaults, then the scenario's profile (controller/profiles.toml), then [set]."""
    values = {p.name: float(p.default) for p in load_params(config) if p.name in names}
    profile = load_named("controller/profiles.toml", config)
    if profile.has(env.scenario):
        section = profile.sub(env.scenario)
        values.update({k: section.number(k) for k in section.keys() if k in names})
    values.update({k: v for k, v in env.overrides.items() if k in names})
    return values


def bounds(names: list[str], config: Path | None, base: dict[str, float]) -> tuple[np.ndarray, np.ndarray]:
    rows = {p.name: p for p in load_params(config)}
    lo = np.array([max(SEARCH[n][0], float(rows[n].min)) for n in names])
    hi = np.array([min(SEARCH[n][1], float(rows[n].max)) for n in names])
    b = np.array([base[n] for n in names])
    return np.minimum(lo, b), np.maximum(hi, b)  # today's point always inside the box


def objectives(results: list[dict[str, Any]]) -> dict[str, float]:
    ok = [r["metrics"] for r in results if "metrics" in r]
    if not ok:
        return {"worst_lumbar_N": FAILED, "worst_pelvis_g": FAILED, "p_end_stop": 1.0, "mean_stroke_margin_m": -FAILED}
    return {"worst_lumbar_N": max(float(m["lumbar_peak_N"] or 0.0) for m in ok),
            "worst_pelvis_g": max(float(m["pelvis_peak_g"]) for m in ok),
            "p_end_stop": (sum(bool(m["end_stop_impact"]) for m in ok) + len(results) - len(ok)) / len(results),
            "mean_stroke_margin_m": float(np.mean([m["stroke_margin_m"] for m in ok]))}


def as_minimised(obj: dict[str, float]) -> list[float]:
    return [obj["worst_lumbar_N"], obj["worst_pelvis_g"], obj["p_end_stop"], -obj["mean_stroke_margin_m"]]


def pareto_indices(F: np.ndarray) -> list[int]:
    """Indices of the non-dominated rows of F (minimised), first occurrence of duplicates only."""
    keep: list[int] = []
    for i in range(len(F)):
        dominated = any(np.all(F[j] <= F[i]) and np.any(F[j] < F[i]) for j in range(len(F)) if j != i)
        duplicate = any(np.array_equal(F[j], F[i]) for j in keep)
        if not dominated and not duplicate:
            keep.append(i)
    return keep


def choose(F: np.ndarray, front: list[int]) -> int:
    sub = F[front]
    best_end = sub[:, 2].min()
    eligible = [k for k in range(len(front)) if sub[k, 2] == best_end]
    lo, hi = sub.min(axis=0), sub.max(axis=0)
    span = np.where(hi > lo, hi - lo, 1.0)
    distance = [float(np.linalg.norm((sub[k] - lo) / span)) for k in eligible]
    return front[eligible[int(np.argmin(distance))]]


def tune(env: Envelope, samples: int | None, generations: int, population: int, seed: int, impl: str,
         workers: int, scheduler: str | None, config: Path | None, plot: Path | None = None,
         write: bool = False) -> dict[str, Any]:
    from pymoo.algorithms.moo.nsga2 import NSGA2  # type: ignore[import-untyped]
    from pymoo.core.problem import Problem  # type: ignore[import-untyped]

    names = tuned_names(env)
    base = baseline(env, names, config)
    lo, hi = bounds(names, config, base)
    n = samples or min(env.samples, DEFAULT_SAMPLES)
    small = replace(env, samples=n) if env.sampling != "grid" else env
    drops = drop_specs(small, impl, config)
    snap = snapshot(config)
    rng = np.random.default_rng(seed)
    x0 = np.vstack([np.array([base[k] for k in names]), lo + rng.random((population - 1, len(names))) * (hi - lo)])
    problem = Problem(n_var=len(names), n_obj=len(OBJECTIVES), xl=lo, xu=hi)
    algorithm = NSGA2(pop_size=population, sampling=x0, eliminate_duplicates=True)
    algorithm.setup(problem, termination=("n_gen", generations), seed=seed, verbose=False)
    archive: list[dict[str, Any]] = []
    with executor(workers=workers, scheduler=scheduler) as batch:
        while algorithm.has_next():
            pop = algorithm.ask()
            X = pop.get("X")
            candidates = [{k: float(v) for k, v in zip(names, x, strict=True)} for x in X]
            specs = [replace(d, index=c * len(drops) + d.index, overrides=dict(d.overrides, **cand))
                     for c, cand in enumerate(candidates) for d in drops]
            results = execute_on(batch, specs, snap, progress=False)
            rows: list[list[float]] = []
            for c, cand in enumerate(candidates):
                obj = objectives(results[c * len(drops):(c + 1) * len(drops)])
                failed = sum("error" in r for r in results[c * len(drops):(c + 1) * len(drops)])
                archive.append({"params": cand, "objectives": obj, "failed": failed})
                rows.append(as_minimised(obj))
            pop.set("F", np.array(rows))
            algorithm.tell(infills=pop)
    start = [a["params"] for a in archive].index(base) if base in [a["params"] for a in archive] else None
    if start is None:  # not in NSGA-II's first population (it never should be): scored on its own
        with executor(workers=workers, scheduler=scheduler) as batch:
            specs = [replace(d, overrides=dict(d.overrides, **base)) for d in drops]
            archive.insert(0, {"params": base, "objectives": objectives(execute_on(batch, specs, snap,
                                                                                   progress=False))})
    else:
        archive.insert(0, archive.pop(start))
    F = np.array([as_minimised(a["objectives"]) for a in archive])
    front = pareto_indices(F)
    chosen = choose(F, front)
    result: dict[str, Any] = {
        "pareto": [{"params": archive[i]["params"], "objectives": archive[i]["objectives"]} for i in front],
        "chosen": {"params": archive[chosen]["params"], "objectives": archive[chosen]["objectives"]},
        "baseline": {"params": archive[0]["params"], "objectives": archive[0]["objectives"]},
        "rule": "lowest P(end-stop impact), then nearest the ideal point in objectives scaled to [0, 1] over the "
                "Pareto set",
        "definitions": (__doc__ or "").split("all minimised:\n", 1)[-1].split("The current", 1)[0].rstrip(),
        "evaluated": len(archive), "drops_per_candidate": len(drops), "generations": generations,
        "population": population, "envelope": env.file, "tuned": names,
        "search_box": {k: [float(a), float(b)] for k, a, b in zip(names, lo, hi, strict=True)}, "notes": []}
    profile = load_named("controller/profiles.toml", config)
    shadowed = [k for k in profile.sub(env.scenario).keys() if k in names] if profile.has(env.scenario) else []
    if shadowed:
        result["notes"].append(f"controller/profiles.toml [{env.scenario}] sets {', '.join(shadowed)}, which "
                               "override params.toml's defaults in simulation" +
                               (": --write sets them there as well" if write else ""))
    if plot is not None:
        plot_pareto(plot, F, front, chosen)
        result["plot"] = str(plot)
    if write:
        chosen_params = archive[chosen]["params"]
        result["diff"] = write_defaults(chosen_params, config)
        if shadowed:  # the scenario's profile would hide the tuned values: they are the scenario's, so set them there
            result["diff"] += write_profile({k: chosen_params[k] for k in shadowed}, env.scenario, config)
        result["notes"].append("run `mrseat codegen` to carry the new defaults into firmware/gen (and `mrseat "
                               "params set` for a device already running)")
    return result


def write_defaults(values: dict[str, float], config: Path | None) -> str:
    """Set each parameter's `default` in params.toml (of config); the unified diff. The file is checked by
    load_params before it replaces the old one."""
    path = (config or config_dir()) / "params.toml"
    old = path.read_text()
    rows = {p.name: p for p in load_params(config)}
    new = old
    for name, value in values.items():
        literal = float(np.float32(value)) if rows[name].type == "f32" else int(value)
        new = set_keys(new, name, {"default": repr(literal)}, add=False)
    import shutil
    import tempfile

    probe = Path(tempfile.mkdtemp(prefix="mrseat-robust-"))
    try:  # the new table is checked as a whole before it replaces the old one
        (probe / "params.toml").write_text(new)
        load_params(probe)
    finally:
        shutil.rmtree(probe, ignore_errors=True)
    _replace(path, new)
    return "".join(difflib.unified_diff(old.splitlines(keepends=True), new.splitlines(keepends=True),
                                        str(path), str(path)))


def write_profile(values: dict[str, float], scenario: str, config: Path | None) -> str:
    """Set KEY = value in controller/profiles.toml's [scenario] table (keys it already sets); the unified diff."""
    path = (config or config_dir()) / "controller" / "profiles.toml"
    old = path.read_text()
    new = set_keys(old, scenario, {k: repr(float(np.float32(v))) for k, v in values.items()}, add=False)
    _replace(path, new)
    load_named("controller/profiles.toml", config)  # still TOML
    return "".join(difflib.unified_diff(old.splitlines(keepends=True), new.splitlines(keepends=True),
                                        str(path), str(path)))


def _replace(path: Path, text: str) -> None:
    """Write atomically: a reader sees the old file or the new one, never half of it."""
    partial = path.with_name(f".{path.name}.partial")
    partial.write_text(text)
    partial.replace(path)


def plot_pareto(path: Path, F: np.ndarray, front: list[int], chosen: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pairs = [(0, 1, "worst lumbar load, N", "worst pelvis, g"), (2, 3, "P(end-stop impact)",
                                                                  "-mean stroke margin, m")]
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, (i, j, xl, yl) in zip(axes, pairs, strict=True):
        ax.scatter(F[:, i], F[:, j], c="0.7", s=12, label="candidates")
        ax.scatter(F[front, i], F[front, j], c="tab:blue", s=20, label="Pareto set")
        ax.scatter(F[0, i], F[0, j], marker="s", facecolors="none", edgecolors="k", s=60, label="baseline")
        ax.scatter(F[chosen, i], F[chosen, j], marker="*", c="tab:red", s=120, label="chosen")
        ax.set_xlabel(xl)
        ax.set_ylabel(yl)
    axes[0].legend(fontsize=7)
    fig.suptitle("tune robust: NSGA-II candidates over the envelope (all minimised)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
