"""Tables, summary, targets and plots of :func:`elbowroom.evaluate.evaluate`.

Columnar results go to Parquet when pyarrow is installed (optional), else CSV with
the same columns. Everything written here is a function of the scenario results
only (no timings), so the same seed gives byte-identical tables.

``samples``: one row per scenario, method and sample: ``t_s``; ``alpha_rad``
(commanded arm angle); ``margin_m`` (smallest safety margin of all obstacle
elements at the commanded posture); ``oracle_margin_m`` and ``bound_tol_m`` (the
oracle's margin at that sample and the grid tolerance of its bound);
``infeasible`` (flagged by the method; always False for ``none``);
``within_limits``; ``joint_speed_fraction`` (largest joint speed over its limit,
first-order difference to the previous sample); ``joint_acceleration_fraction`` and
``joint_jerk_fraction`` (largest joint acceleration and jerk over their limits, second
and third backward differences, 0 where undefined:
:func:`elbowroom.experiments.evaluate.limit_fractions`); ``accel_demanded`` (the
acceleration guard found no arm angle near the request within the limits: the pose's own
motion, or the stage's lag, asks for more; always False without the stage);
``tracking_m`` and ``tracking_rad`` (the executed flange's position and rotation error
against the target). ``scenarios``:
:func:`elbowroom.experiments.evaluate.metrics` per scenario and method, with the scenario's
task kind, arm count, pole and hand-speed bound. ``poles``: the paper method's
metrics per scenario and sweep pole. ``scenarios.json``: every drawn parameter.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from .._atomic import atomic_path, write_text

#: Joint speed at the limit within rounding of q (rad) still counts as within it.
SPEED_TOL = 1e-9
SAMPLE_COLUMNS = (
    "scenario", "method", "sample", "t_s", "alpha_rad", "margin_m", "oracle_margin_m",
    "bound_tol_m", "infeasible", "within_limits", "joint_speed_fraction", "tracking_m",
    "tracking_rad", "joint_acceleration_fraction", "joint_jerk_fraction", "accel_demanded",
)  # fmt: skip
#: Methods that run through the hardware stage when it is on (the others are bounds).
STAGED_METHODS = ("none", "paper", "exact")


def _have_pyarrow() -> bool:
    try:
        import pyarrow
        import pyarrow.parquet  # noqa: F401
    except ImportError:
        return False
    return True


def _sample_columns(results: list[dict], methods) -> dict[str, np.ndarray]:
    cols: dict[str, list] = {c: [] for c in SAMPLE_COLUMNS}
    for r in results:
        n = len(r["t"])
        om = r["oracle_margin"] if r["oracle_margin"] is not None else np.full(n, np.nan)
        tol = r["bound_tol"] if r["bound_tol"] is not None else np.full(n, np.nan)
        for m in methods:
            s = r["samples"][m]
            cols["scenario"].append(np.full(n, r["index"], np.int32))
            cols["method"].append(np.full(n, m, dtype=object))
            cols["sample"].append(np.arange(n, dtype=np.int32))
            cols["t_s"].append(r["t"])
            cols["alpha_rad"].append(s["alpha"])
            cols["margin_m"].append(s["margin"])
            cols["oracle_margin_m"].append(om)
            cols["bound_tol_m"].append(tol)
            cols["infeasible"].append(s["infeasible"])
            cols["within_limits"].append(s["within_limits"])
            cols["joint_speed_fraction"].append(s["joint_speed_fraction"])
            cols["tracking_m"].append(s["tracking_m"])
            cols["tracking_rad"].append(s["tracking_rad"])
            cols["joint_acceleration_fraction"].append(s["joint_acceleration_fraction"])
            cols["joint_jerk_fraction"].append(s["joint_jerk_fraction"])
            cols["accel_demanded"].append(s["accel_demanded"])
    return {k: np.concatenate(v) for k, v in cols.items()}


def _write(out: Path, name: str, columns: dict, parquet: bool) -> Path:
    """One table as name.parquet or name.csv (the other format's stale file removed)."""
    path = out / f"{name}.{'parquet' if parquet else 'csv'}"
    (out / f"{name}.{'csv' if parquet else 'parquet'}").unlink(missing_ok=True)
    if parquet:
        import pyarrow as pa
        import pyarrow.parquet as pq

        with atomic_path(path) as tmp:
            pq.write_table(pa.table({k: list(v) if isinstance(v, list) else v
                                     for k, v in columns.items()}), tmp)  # fmt: skip
        return path
    keys = list(columns)
    n = len(columns[keys[0]]) if keys else 0
    with atomic_path(path) as tmp, tmp.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(keys)
        for i in range(n):
            w.writerow([_cell(columns[k][i]) for k in keys])
    return path


def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool | np.bool_):
        return str(bool(v))
    if isinstance(v, float | np.floating):
        return repr(float(v))
    if isinstance(v, np.integer):
        return str(int(v))
    return str(v)


def _rows_to_columns(rows: list[dict]) -> dict[str, list]:
    keys = list(rows[0]) if rows else []
    return {k: [row[k] for row in rows] for k in keys}


def write_tables(out: Path, results: list[dict], methods) -> tuple[str, list[Path]]:
    """samples, scenarios and poles tables; returns the format and the paths."""
    parquet = _have_pyarrow()
    files = [_write(out, "samples", _sample_columns(results, methods), parquet)]
    rows = [row for r in results for row in r["rows"]]
    files.append(_write(out, "scenarios", _rows_to_columns(rows), parquet))
    sweep = [row for r in results for row in r["sweep"]]
    if sweep:
        files.append(_write(out, "poles", _rows_to_columns(sweep), parquet))
    meta = [{"scenario": r["index"], **r["meta"]} for r in results]
    write_text(out / "scenarios.json", json.dumps(meta, indent=1) + "\n")
    files.append(out / "scenarios.json")
    return ("parquet" if parquet else "csv"), files


# --------------------------------------------------------------------------- summary


def _pooled(results, method, key):
    return np.concatenate([r["samples"][method][key] for r in results])


def summarize(results: list[dict], methods) -> list[dict]:
    """One row per method over all scenarios (pooled samples; peaks are maxima)."""
    table = []
    for m in methods:
        rows = [row for r in results for row in r["rows"] if row["method"] == m]
        margin = _pooled(results, m, "margin")
        finite = margin[np.isfinite(margin)]
        infeasible = [row["infeasible"] for row in rows]
        above = [row["above_oracle"] for row in rows]
        demanded = [row.get("accel_demanded") for row in rows]
        table.append({
            "method": m,
            "scenarios": len(rows),
            "samples": int(margin.size),
            "share_negative": float(np.mean(margin < 0.0)),
            "scenarios_with_negative": int(sum(row["share_negative"] > 0 for row in rows)),
            "min_margin_m": float(finite.min()) if finite.size else math.nan,
            "p1_margin_m": float(np.percentile(finite, 1)) if finite.size else math.nan,
            "peak_joint_speed_fraction": max(row["peak_joint_speed_fraction"] for row in rows),
            "peak_dalpha_rad_s": max(row["peak_dalpha_rad_s"] for row in rows),
            "peak_d2alpha_rad_s2": max(row["peak_d2alpha_rad_s2"] for row in rows),
            "median_peak_d2alpha_rad_s2": float(np.median([row["peak_d2alpha_rad_s2"]
                                                           for row in rows])),
            "max_tracking_m": max(row["max_tracking_m"] for row in rows),
            "infeasible": None if None in infeasible else int(sum(infeasible)),
            "nan_count": int(sum(row["nan_count"] for row in rows)),
            "outside_limits": int(sum(row["outside_limits"] for row in rows)),
            "above_oracle": None if None in above else int(sum(above)),
            "off_pose": int(sum(row["off_pose"] for row in rows)),
            "hardware_stage": all(row.get("hardware_stage", False) for row in rows),
            "peak_joint_acceleration_fraction": max(row["peak_joint_acceleration_fraction"]
                                                    for row in rows),
            "median_peak_joint_acceleration_fraction": float(np.median(
                [row["peak_joint_acceleration_fraction"] for row in rows])),
            "peak_joint_jerk_fraction": max(row["peak_joint_jerk_fraction"] for row in rows),
            "samples_above_acceleration": int(sum(row["samples_above_acceleration"]
                                                  for row in rows)),
            "samples_above_jerk": int(sum(row["samples_above_jerk"] for row in rows)),
            "accel_demanded": None if None in demanded else int(sum(demanded)),
        })  # fmt: skip
    return table


def _target(name, value, target, passed) -> dict:
    return {"target": name, "value": value, "required": target, "passed": passed}


def _limit_targets(summary: list[dict]) -> list[dict]:
    """Issue 14: no sample above the joint acceleration and jerk limits, for every method
    run through the hardware stage; the samples flagged ``accel_demanded`` counted.
    Informational for methods run without the stage."""
    out = []
    for row in summary:
        m = row["method"]
        if m not in STAGED_METHODS:
            continue
        staged = row["hardware_stage"]
        how = "hardware stage" if staged else "own commands, no hardware stage"
        for key, what in (("samples_above_acceleration", "acceleration"),
                          ("samples_above_jerk", "jerk")):  # fmt: skip
            v = row[key]
            out.append(_target(f"{m} samples above the joint {what} limits ({how})", v,
                               "== 0" if staged else "(informational)",
                               (v == 0) if staged else None))  # fmt: skip
        if row["accel_demanded"] is not None:
            # The guard's flag: no arm angle near the request is within the limits (the
            # pose's own motion or the stage's lag asks for more; Avoider's docs).
            out.append(_target(f"  {m} samples flagged accel_demanded (no arm angle near the"
                               " request within the limits)", row["accel_demanded"],
                               "(informational)", None))  # fmt: skip
    return out


def targets(results: list[dict], summary: list[dict], methods) -> list[dict]:
    """The issues' targets (issues 4 and 14), measured; ``passed`` None where not
    measurable."""
    by = {row["method"]: row for row in summary}
    out = []
    need = {"exact", "oracle", "paper"}
    if not need <= set(methods):
        missing = ", ".join(sorted(need - set(methods)))
        return [_target(f"exact vs oracle and paper ({missing} not run)", None, None, None),
                *_limit_targets(summary)]  # fmt: skip
    ex = _pooled(results, "exact", "margin")
    inf_ex = _pooled(results, "exact", "infeasible")
    om = np.concatenate([r["oracle_margin"] for r in results])
    tol = np.concatenate([r["bound_tol"] for r in results])
    sure = om >= 0.05
    bad = int(np.count_nonzero(sure & (ex < -1e-3)))
    out.append(_target(f"exact samples below -1 mm where oracle >= 50 mm (of {int(sure.sum())})",
                       bad, "== 0", bad == 0))  # fmt: skip
    sp, se, so = (by[m]["share_negative"] for m in ("paper", "exact", "oracle"))
    ratio = se / sp if sp > 0 else (0.0 if se == 0 else math.inf)
    out.append(_target("exact share negative / paper's", ratio, "<= 0.10", ratio <= 0.10))
    diff = 100.0 * abs(se - so)
    out.append(_target("|exact - oracle| share negative, percentage points", diff, "<= 0.5",
                       diff <= 0.5))  # fmt: skip
    v = by["exact"]["peak_joint_speed_fraction"]
    out.append(_target("exact peak joint speed / iiwa 7 limit", v, "<= 1", v <= 1.0 + SPEED_TOL))
    v = by["exact"]["max_tracking_m"]
    if by["exact"].get("hardware_stage"):
        # The executed command lags the pose where the stage limits it (its start from
        # rest, accel_demanded): the IK's own tracking is judged without the stage.
        out.append(_target("exact max tracking error of the executed command, m", v,
                           "(informational)", None))  # fmt: skip
    else:
        out.append(_target("exact max tracking error, m", v, "<= 1e-9", v <= 1e-9))
    v = sum(row["nan_count"] for row in summary)
    out.append(_target("NaN values, all methods", v, "== 0", v == 0))
    false_ok = int(np.count_nonzero(~inf_ex & (om + tol < 0.0)))
    out.append(_target("exact 'feasible' where the oracle finds none (false feasible)", false_ok,
                       "== 0", false_ok == 0))  # fmt: skip
    outside = ~_pooled(results, "exact", "within_limits")
    v = int(np.count_nonzero(~inf_ex & (om + tol < 0.0) & outside))
    out.append(_target("  of which exact is outside the joint limits", v, "(informational)", None))
    alarms = int(np.count_nonzero(inf_ex & (om >= 0.0)))
    out.append(_target("exact 'infeasible' where the oracle finds a feasible angle", alarms,
                       "(informational)", None))  # fmt: skip
    v = sum(row["above_oracle"] or 0 for row in summary)
    out.append(_target("samples above the oracle bound, all methods (on the pose)", v, "== 0",
                       v == 0))  # fmt: skip
    if "hindsight" in by:
        # What the joint speed limits allow at all (informational): hindsight is the
        # best speed-admissible path knowing the future (elbowroom.experiments.oracles).
        sh = by["hindsight"]["share_negative"]
        out.append(_target("hindsight (best speed-admissible path) share negative, %",
                           100.0 * sh, "(informational)", None))  # fmt: skip
        out.append(_target("|hindsight - oracle| share negative, percentage points",
                           100.0 * abs(sh - so), "(informational)", None))  # fmt: skip
        out.append(_target("|exact - hindsight| share negative, percentage points",
                           100.0 * abs(se - sh), "(informational)", None))  # fmt: skip
        fewest = [r.get("hindsight_protected_bad") for r in results]
        if None not in fewest:
            out.append(_target(
                "fewest samples below -1 mm where oracle >= 50 mm, any speed-admissible path",
                int(sum(fewest)), "(informational)", None))  # fmt: skip
    return out + _limit_targets(summary)


def _fmt(key: str, v) -> str:
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)
    if key.endswith("_m") and "tracking" not in key:
        return f"{1000.0 * v:.1f} mm"
    if key.startswith("share"):
        return f"{100.0 * v:.2f} %"
    if isinstance(v, float):
        return f"{v:.3g}"
    return str(v)


_LABELS = {
    "method": "method", "share_negative": "margin < 0", "min_margin_m": "min margin",
    "p1_margin_m": "1st pct margin", "peak_joint_speed_fraction": "peak joint speed / limit",
    "peak_dalpha_rad_s": "peak abs dalpha/dt (rad/s)",
    "peak_d2alpha_rad_s2": "peak abs d2alpha/dt2 (rad/s2)",
    "median_peak_d2alpha_rad_s2": "median peak abs d2alpha/dt2",
    "max_tracking_m": "max tracking (m)",
    "infeasible": "flagged infeasible", "nan_count": "NaN", "outside_limits": "outside limits",
    "above_oracle": "above oracle",
    # Issue 14, appended so that the columns before keep their places.
    "peak_joint_acceleration_fraction": "peak joint accel / limit",
    "peak_joint_jerk_fraction": "peak joint jerk / limit",
    "samples_above_acceleration": "samples above accel limit",
    "samples_above_jerk": "samples above jerk limit",
    "accel_demanded": "flagged accel_demanded",
    "off_pose": "off the pose",
    "hardware_stage": "hardware stage",
}  # fmt: skip


def markdown_summary(summary: list[dict]) -> str:
    """The summary table in Markdown (columns of a summary without a key: n/a)."""
    keys = list(_LABELS)
    lines = ["| " + " | ".join(_LABELS[k] for k in keys) + " |",
             "|" + "---|" * len(keys)]  # fmt: skip
    for row in summary:
        lines.append("| " + " | ".join(_fmt(k, row.get(k)) for k in keys) + " |")
    return "\n".join(lines)


def markdown_targets(rows: list[dict]) -> str:
    lines = ["| target | value | required | passed |", "|---|---|---|---|"]
    for t in rows:
        v = t["value"]
        vs = "n/a" if v is None else (f"{v:.4g}" if isinstance(v, float) else str(v))
        ok = {True: "yes", False: "NO", None: "-"}[t["passed"]]
        lines.append(f"| {t['target']} | {vs} | {t['required'] or '-'} | {ok} |")
    return "\n".join(lines)


def sweep_summary(results: list[dict]) -> list[dict]:
    """The paper method per sweep pole, over scenarios."""
    rows = [row for r in results for row in r["sweep"]]
    out = []
    for p in sorted({row["pole_per_s"] for row in rows}):
        sel = [row for row in rows if row["pole_per_s"] == p]
        out.append({
            "pole_per_s": p,
            "share_negative": float(np.mean([row["share_negative"] for row in sel])),
            "min_margin_m": min(row["min_margin_m"] for row in sel),
            "median_p1_margin_m": float(np.median([row["p1_margin_m"] for row in sel])),
            "median_peak_d2alpha_rad_s2": float(np.median([row["peak_d2alpha_rad_s2"]
                                                           for row in sel])),
            "peak_joint_speed_fraction": max(row["peak_joint_speed_fraction"] for row in sel),
        })  # fmt: skip
    return out


def write_summary(out: Path, summary, target_rows, results, methods, fmt, seed, n_samples, dt):
    """summary.csv, summary.md, targets.json, poles_summary.csv."""
    files = []
    cols = _rows_to_columns(summary)
    with atomic_path(out / "summary.csv") as tmp, tmp.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(list(cols))
        for i in range(len(summary)):
            w.writerow([_cell(cols[k][i]) for k in cols])
    files.append(out / "summary.csv")
    sweep = sweep_summary(results)
    if sweep:
        sc = _rows_to_columns(sweep)
        with atomic_path(out / "poles_summary.csv") as tmp, tmp.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(list(sc))
            for i in range(len(sweep)):
                w.writerow([_cell(sc[k][i]) for k in sc])
        files.append(out / "poles_summary.csv")
    write_text(out / "targets.json", json.dumps(target_rows, indent=2) + "\n")
    files.append(out / "targets.json")
    fmt_text = "Parquet (pyarrow)" if fmt == "parquet" else "CSV (pyarrow not installed)"
    staged = [row["method"] for row in summary if row["method"] in STAGED_METHODS]
    if not staged:
        stage_text = ""
    elif all(row["hardware_stage"] for row in summary if row["method"] in staged):
        stage_text = (
            f"{', '.join(staged)} ran through the hardware stage (acceleration guard and"
            " jerk-limited Ruckig stage): their joints and margins are the executed commands;"
            " the stage starts at rest at the first command. hindsight and oracle are bounds"
            " on arm-angle paths (hindsight with the joint speed limits only, the oracle with"
            " none) and never run through it: their acceleration and jerk are not judged."
            " Acceleration and jerk: backward differences of the joints at dt, as fractions"
            " of robot.max_acceleration and robot.max_jerk."
        )
    else:
        stage_text = (
            f"{', '.join(staged)} ran without the hardware stage (--no-hardware-stage): the"
            " methods' own commands. Acceleration and jerk: backward differences of the"
            " joints at dt, as fractions of robot.max_acceleration and robot.max_jerk."
        )
    md = [
        "# Evaluation",
        "",
        f"{len(results)} random scenarios (seed {seed}), {n_samples} samples each at dt ="
        f" {dt:g} s; methods: {', '.join(methods)}.",
        "Margins are the smallest signed distance of any human-arm segment to the safety"
        " volume (d_cmin 0.10 m, d_cmax 0.20 m) at the commanded posture, pooled over all"
        " samples; peaks are maxima over scenarios.",
        ""
        if "exact" in methods
        else "`exact` was not available (Avoider.METHODS) and is not in the table.",
        f"Per-sample results: samples.{fmt} ({fmt_text}); per scenario: scenarios.{fmt}.",
        stage_text,
        "",
        "## Per method",
        "",
        markdown_summary(summary),
        "",
        "## Targets (issues 4 and 14)",
        "",
        markdown_targets(target_rows),
        "",
    ]
    if sweep:
        md += ["## Paper method across poles (clearance vs smoothness)", "",
               "| pole (1/s) | margin < 0 | min margin | median 1st pct margin |"
               " median peak abs d2alpha/dt2 | peak joint speed / limit |",
               "|---|---|---|---|---|---|"]  # fmt: skip
        for row in sweep:
            md.append(
                f"| {row['pole_per_s']:g} | {_fmt('share', row['share_negative'])} |"
                f" {_fmt('min_margin_m', row['min_margin_m'])} |"
                f" {_fmt('p1_margin_m', row['median_p1_margin_m'])} |"
                f" {row['median_peak_d2alpha_rad_s2']:.3g} |"
                f" {row['peak_joint_speed_fraction']:.3g} |"
            )
        md.append("")
    write_text(out / "summary.md", "\n".join(md))
    files.append(out / "summary.md")
    return files


# --------------------------------------------------------------------------- plots


_COLOURS = {"none": "C0", "paper": "C1", "exact": "C2", "oracle": "C3", "hindsight": "C4"}


def write_plots(out: Path, results: list[dict], methods) -> list[Path]:
    """margins.png (distributions per method) and pole_tradeoff.png (paper method)."""
    from matplotlib.figure import Figure

    files = []
    fig = Figure(figsize=(11, 4.2), layout="constrained")
    ax_h, ax_c = fig.subplots(1, 2)
    lo_mm, hi_mm = -250.0, 500.0
    bins = np.linspace(lo_mm, hi_mm, 151)
    for m in methods:
        mm = 1000.0 * _pooled(results, m, "margin")
        mm = mm[np.isfinite(mm)]
        c = _COLOURS.get(m)
        ax_h.hist(np.clip(mm, lo_mm, hi_mm), bins=bins, histtype="step", label=m, color=c)
        srt = np.sort(mm)
        ax_c.plot(srt, np.arange(1, srt.size + 1) / srt.size, label=m, color=c)
    for ax in (ax_h, ax_c):
        ax.axvline(0.0, color="k", lw=0.8)
        ax.legend()
    ax_h.set(yscale="log", xlabel="margin (mm, clipped)", ylabel="samples",
             title="Per-sample safety margin")  # fmt: skip
    ax_c.set(xlim=(lo_mm, 100.0), ylim=(0.0, None), xlabel="margin (mm)",
             ylabel="share of samples <= margin", title="Lower tail (ECDF)")  # fmt: skip
    with atomic_path(out / "margins.png") as tmp:
        fig.savefig(tmp, dpi=110)
    files.append(out / "margins.png")
    sweep = sweep_summary(results)
    if sweep:
        fig = Figure(figsize=(6.5, 4.5), layout="constrained")
        ax = fig.subplots()
        x = [max(row["median_peak_d2alpha_rad_s2"], 1e-9) for row in sweep]
        y = [100.0 * row["share_negative"] for row in sweep]
        ax.plot(x, y, "o-", label="paper, pole sweep", color=_COLOURS["paper"])
        for xi, yi, row in zip(x, y, sweep, strict=True):
            ax.annotate(f"p={row['pole_per_s']:g}", (xi, yi), textcoords="offset points",
                        xytext=(4, 4), fontsize=8)  # fmt: skip
        summ = {row["method"]: row for row in summarize(results, methods)}
        for m, style in (("exact", "s"), ("hindsight", "D"), ("oracle", "^")):
            if m in summ:
                y.append(100.0 * summ[m]["share_negative"])
                ax.plot([max(summ[m]["median_peak_d2alpha_rad_s2"], 1e-9)], [y[-1]], style,
                        label=m, color=_COLOURS[m])  # fmt: skip
        if "none" in summ:
            y.append(100.0 * summ["none"]["share_negative"])
            ax.axhline(y[-1], color=_COLOURS["none"], ls="--", label="none (alpha = 0)")
        ax.set_ylim(0.0, 1.1 * max(max(y), 1e-3))
        ax.set(xscale="log", xlabel="median over scenarios of peak abs d2alpha/dt2 (rad/s2)",
               ylabel="samples with margin < 0 (%)", title="Clearance vs smoothness")  # fmt: skip
        ax.legend()
        with atomic_path(out / "pole_tradeoff.png") as tmp:
            fig.savefig(tmp, dpi=110)
        files.append(out / "pole_tradeoff.png")
    return files
