"""The checks and summary tables of a ``reproduce`` or ``simulate`` run: integrity checks
(NaN, joint jumps, joint-limit excursions), the filter-pole study, and the tables the
command prints."""

from __future__ import annotations

import math

__all__ = ["JUMP_FACTOR", "checks", "pole_study", "print_tables"]

#: A joint "jumps" when one sample moves it further than its speed limit allows in T;
#: the factor admits rounding in q (rad) of a run exactly at the limit.
JUMP_FACTOR = 1.0 + 1e-9
_RAD2DEG = 180.0 / math.pi


# ---------------------------------------------------------------------- checks
def checks(record) -> dict:
    """Integrity checks of a run: NaN, joint jumps, joint-limit excursions."""
    import numpy as np

    arrays = {k: getattr(record, k) for k in record._ARRAYS}
    # Obstacles may hold NaN: missing tracker points, a documented input (counted apart).
    nan_fields = [
        k
        for k, v in arrays.items()
        if k != "obstacles" and v.dtype.kind == "f" and np.isnan(v).any()
    ]
    obs = np.asarray(record.obstacles, dtype=float)
    missing = int((~np.isfinite(obs).all(axis=(-2, -1))).sum()) if obs.ndim == 4 else 0
    speed = np.asarray(record.meta["max_speed"])
    step = np.abs(np.diff(record.q, axis=0)) / (speed * record.dt)
    jumps = np.nonzero((step > JUMP_FACTOR).any(axis=1))[0] + 1
    lower = np.asarray(record.meta["lower"])
    upper = np.asarray(record.meta["upper"])
    excess = np.maximum(lower - record.q, record.q - upper).clip(min=0.0)
    excursions = {
        f"A{j + 1}": {
            "share_of_samples": float(np.mean(excess[:, j] > 0.0)),
            "max_excess_deg": float(excess[:, j].max() * _RAD2DEG),
        }
        for j in range(7)
        if np.any(excess[:, j] > 0.0)
    }
    return {
        "nan_fields": nan_fields,
        "missing_obstacle_samples": missing,
        "max_step_over_speed_limit": float(step.max()) if step.size else 0.0,
        "joint_jump_samples": jumps[:100].tolist(),
        "joint_jump_count": int(jumps.size),
        "joint_limit_excursions": excursions,
    }


def pole_study(scenario, poles, method: str) -> list[dict]:
    from .simulation import run, run_batch

    out = []
    for p in poles:
        sc = scenario.replace(pole=float(p))
        rec = run_batch(sc) if method == "paper" else run(sc, method)
        out.append(rec.summary())
    return out


# ---------------------------------------------------------------------- table
def _fmt(x, unit="", scale=1.0, digits=3) -> str:
    if x is None:
        return "n/a"
    return f"{x * scale:.{digits}g}{unit}"


def _rows(summary: dict, checks: dict) -> list[tuple[str, str]]:
    per = summary["peak_joint_speed_fraction_per_joint"]
    worst = max(range(7), key=lambda j: per[j])
    exc = checks["joint_limit_excursions"]
    exc_text = (
        "; ".join(
            f"{k}: {100 * v['share_of_samples']:.1f} % of samples, up to"
            f" {v['max_excess_deg']:.1f} deg"
            for k, v in exc.items()
        )
        or "none"
    )
    runtime = summary.get("runtime_s")
    n = summary["samples"]
    rt = (
        "n/a"
        if runtime is None
        else (f"{runtime:.3f} s ({1e3 * runtime / n:.2f} ms/step; paper: 3.68 s in MATLAB)")
    )
    return [
        (
            "scenario",
            f"{summary['scenario']} ({summary['robot']}, {n} samples,"
            f" T = {summary['dt_s']} s, p = {summary['pole_per_s']} 1/s)",
        ),
        (
            "safety volume d_cmin / d_cmax",
            f"{summary['r_min_m'] * 1e3:.0f} / {summary['r_max_m'] * 1e3:.0f} mm",
        ),
        ("minimum clearance (links)", _fmt(summary["min_clearance_m"], " mm", 1e3, 4)),
        ("minimum margin (safety volume)", _fmt(summary["min_margin_m"], " mm", 1e3, 4)),
        ("samples with margin < 0", _fmt(summary["share_margin_negative"], " %", 100, 3)),
        ("samples in imminent collision", _fmt(summary["share_imminent"], " %", 100, 3)),
        (
            "max tracking error",
            f"{summary['max_tracking_position_m']:.2e} m,"
            f" {summary['max_tracking_rotation_rad']:.2e} rad",
        ),
        (
            "peak joint speed / iiwa limit",
            f"{100 * summary['peak_joint_speed_fraction']:.1f} % (A{worst + 1})",
        ),
        ("peak |d alpha_f/dt|", _fmt(summary["peak_abs_dalpha_f_rad_s"], " rad/s", 1, 4)),
        ("peak |d2 alpha_f/dt2|", _fmt(summary["peak_abs_d2alpha_f_rad_s2"], " rad/s^2", 1, 4)),
        ("runtime (computation)", rt),
        ("joint-limit excursions", exc_text),
        (
            "joint jumps (|dq| > v_max T)",
            f"{checks['joint_jump_count']} samples (largest step"
            f" {100 * checks['max_step_over_speed_limit']:.1f} %"
            " of v_max T)",
        ),
        ("NaN in the record", ", ".join(checks["nan_fields"]) or "none"),
        ("obstacle samples missing (tracker)", str(checks["missing_obstacle_samples"])),
    ]


def _study_rows(study: list[dict]) -> list[tuple[str, ...]]:
    return [
        (
            f"{s['pole_per_s']:g}",
            _fmt(s["min_clearance_m"], "", 1e3, 4),
            _fmt(s["min_margin_m"], "", 1e3, 4),
            f"{100 * s['share_margin_negative']:.1f}",
            f"{s['peak_abs_dalpha_f_rad_s']:.4g}",
            f"{100 * s['peak_joint_speed_fraction']:.1f}",
        )
        for s in study
    ]


_STUDY_HEAD = (
    "pole (1/s)",
    "min clearance (mm)",
    "min margin (mm)",
    "margin < 0 (%)",
    "peak |dalpha_f/dt| (rad/s)",
    "peak joint speed (%)",
)


def print_tables(summary: dict, checks: dict, study: list[dict]) -> None:
    rows = _rows(summary, checks)
    srows = _study_rows(study)
    try:
        from rich.console import Console
        from rich.table import Table
    except ImportError:
        width = max(len(k) for k, _ in rows)
        print("\nSummary")
        for k, v in rows:
            print(f"  {k:<{width}}  {v}")
        if srows:
            print("\nFilter pole trade-off")
            widths = [max(len(h), *(len(r[c]) for r in srows)) for c, h in enumerate(_STUDY_HEAD)]
            print("  " + "  ".join(h.rjust(w) for h, w in zip(_STUDY_HEAD, widths, strict=True)))
            for r in srows:
                print("  " + "  ".join(v.rjust(w) for v, w in zip(r, widths, strict=True)))
        return
    console = Console(soft_wrap=False)
    table = Table(title="elbowroom run summary", show_header=True, header_style="bold")
    table.add_column("quantity")
    table.add_column("value")
    for k, v in rows:
        table.add_row(k, v)
    console.print(table)
    if srows:
        st = Table(title="Filter pole trade-off (same scenario)", header_style="bold")
        for h in _STUDY_HEAD:
            st.add_column(h, justify="right")
        for r in srows:
            st.add_row(*r)
        console.print(st)
