"""Plots of speed and separation monitoring (:mod:`elbowroom.ssm`).

:func:`ssm_rate` and :func:`ssm_separation` take a :class:`~elbowroom.RunRecord` of
``run(..., ssm=...)`` (its ``rate``, ``progress``, ``separation``, ``protective`` and
``stop``) and an optional ``ax``, and return the axes, like :mod:`elbowroom.viz.plots`.
:func:`ssm_evaluation` takes the rows of ``elbowroom evaluate --ssm`` (and optionally
those of ``--ssm-bound``).
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from .plots import DPI, MM_PER_M, _axes, new_axes

__all__ = [
    "save_ssm_evaluation_figure",
    "save_ssm_figure",
    "ssm_evaluation",
    "ssm_rate",
    "ssm_separation",
]

#: Stop state at rest in a protective stop (elbowroom.ssm.supervisor.HALTED).
_HALTED = 2


def _check(record) -> None:
    if record.rate is None or record.separation is None:
        raise InputError("record: not a supervised run (run(..., ssm=True)): no rate")


def _shade_stops(ax, record) -> None:
    halted = np.asarray(record.stop) == _HALTED
    if halted.any():
        ax.fill_between(
            record.t, 0, 1, where=halted, transform=ax.get_xaxis_transform(),
            color="tab:red", alpha=0.12, lw=0, label="protective stop (at rest)",
        )  # fmt: skip


def ssm_rate(record, ax=None):
    """Task rate ds/dt and progress over time; protective stops shaded."""
    _check(record)
    ax = _axes(ax)
    t = record.t
    ax.plot(t, record.rate, color="tab:blue", lw=1.2, label="rate ds/dt")
    nominal = t[-1] - t[0] if len(t) > 1 else 1.0
    ax.plot(
        t, (record.progress - record.progress[0]) / nominal, color="tab:green", lw=1.2,
        label="progress / nominal duration",
    )  # fmt: skip
    _shade_stops(ax, record)
    thr = (record.progress[-1] - record.progress[0]) / nominal
    ax.set_title(
        f"Task rate under SSM ({record.meta.get('method')}; throughput {thr:.3f})", fontsize=10
    )
    ax.set_xlabel("time t (s)")
    ax.set_ylabel("rate, share")
    ax.set_ylim(-0.02, 1.35)
    ax.set_xlim(t[0], t[-1] if len(t) > 1 else 1.0)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="upper right", framealpha=0.9, ncol=2)
    return ax


def ssm_separation(record, ax=None):
    """Separation S and protective separation distance S_p of the closest pair (mm)."""
    _check(record)
    ax = _axes(ax)
    t = record.t
    ok = np.isfinite(record.separation)
    ax.plot(t[ok], record.separation[ok] * MM_PER_M, color="tab:green", lw=1.2, label="S")
    ax.plot(t[ok], record.protective[ok] * MM_PER_M, color="tab:red", lw=1.2, label="S_p")
    ax.axhline(0.0, color="k", lw=0.7)
    _shade_stops(ax, record)
    below = float(np.mean(record.separation[ok] < record.protective[ok])) if ok.any() else 0.0
    ax.set_title(
        f"Separation vs protective distance, closest pair (S < S_p: {100 * below:.1f} %"
        " of samples)",
        fontsize=10,
    )
    ax.set_xlabel("time t (s)")
    ax.set_ylabel("distance (mm)")
    ax.set_xlim(t[0], t[-1] if len(t) > 1 else 1.0)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="upper right", framealpha=0.9, ncol=3)
    return ax


def save_ssm_figure(record, path, dpi: int = DPI):
    """Both plots, one above the other, as a PNG at ``path`` (atomically); the path."""
    from pathlib import Path

    from .._atomic import atomic_path

    axes = new_axes((7.0, 6.4), ncols=1)
    fig = axes.figure
    fig.clear()
    top, bottom = fig.subplots(2, 1, sharex=True)
    ssm_rate(record, top)
    ssm_separation(record, bottom)
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi)
    return path


#: Colours of the supervised methods (as the evaluation's margins.png: none, paper, exact).
_METHOD_COLOURS = {"none+ssm": "C0", "paper+ssm": "C1", "exact+ssm": "C2"}


def _rows_by_method(rows) -> dict[str, np.ndarray]:
    """Per-method lost throughput (1 - progress / nominal) of ``rows``, in scenario order."""
    if not rows:
        raise InputError("rows: empty (an evaluate --ssm run's 'rows')")
    out: dict[str, list] = {}
    for r in rows:
        try:
            out.setdefault(str(r["method"]), []).append((int(r["scenario"]), float(r["lost"])))
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"rows: expected evaluate --ssm rows, got {r!r} ({exc})") from None
    return {m: np.array([x for _, x in sorted(v)]) for m, v in out.items()}


def ssm_evaluation(rows, bound_rows=None, axes=None):
    """Throughput of the supervised methods over an evaluation's scenarios.

    Parameters
    ----------
    rows : list of dict
        ``ssm.json``'s ``rows`` (``scenario``, ``method``, ``lost``).
    bound_rows : list of dict, optional
        ``ssm_bound.json``'s ``rows`` (``scenario``, ``loss_bound``): the least loss any
        run that obeys SSM has (:mod:`elbowroom.experiments.ssm_bound`).
    axes : pair of Axes, optional

    Returns
    -------
    (Axes, Axes)
        Left: the share of scenarios whose throughput (progress reached / nominal) is at
        most x, per method (and the bound's best possible). Right: the loss summed over
        the scenarios, per method, with the issue's target (a third of none+ssm's) and
        the bound's least loss.
    """
    lost = _rows_by_method(rows)
    if axes is None:
        axes = new_axes((11.0, 4.2), ncols=2)
    ax_c, ax_b = axes
    n = max(len(v) for v in lost.values())
    for m, v in lost.items():
        thr = np.sort(1.0 - v)
        ax_c.step(thr, np.arange(1, thr.size + 1) / thr.size, where="post", label=m,
                  color=_METHOD_COLOURS.get(m))  # fmt: skip
    names = list(lost)
    sums = [float(lost[m].sum()) for m in names]
    ax_b.bar(names, sums, color=[_METHOD_COLOURS.get(m, "C7") for m in names])
    for i, v in enumerate(sums):
        ax_b.annotate(f"{v:.1f}", (i, v), ha="center", va="bottom", fontsize=8)
    if "none+ssm" in lost:
        third = float(lost["none+ssm"].sum()) / 3.0
        ax_b.axhline(third, color="k", ls=":", lw=1.0, label=f"target: none+ssm / 3 = {third:.1f}")
    if bound_rows is not None:
        bound = np.array([float(r["loss_bound"]) for r in sorted(
            bound_rows, key=lambda r: int(r["scenario"]))])  # fmt: skip
        if bound.size != n:
            raise InputError(f"bound_rows: {bound.size} scenarios, the rows have {n}")
        thr = np.sort(1.0 - bound)
        ax_c.step(thr, np.arange(1, thr.size + 1) / thr.size, where="post", color="k",
                  ls="--", label="bound: any SSM-compliant run")  # fmt: skip
        least = float(bound.sum())
        ax_b.axhline(least, color="tab:red", ls="--", lw=1.0,
                     label=f"bound: least loss of any compliant run = {least:.1f}")  # fmt: skip
    ax_c.set(xlim=(0.0, 1.0), ylim=(0.0, 1.02), xlabel="throughput (progress / nominal)",
             ylabel="share of scenarios",
             title=f"Throughput per scenario ({n} scenarios)")  # fmt: skip
    ax_b.set(ylabel="lost throughput, summed", title="Throughput lost",
             ylim=(0.0, 1.35 * max(max(sums), 1e-9)))  # fmt: skip
    ax_c.legend(fontsize=8, loc="lower right")
    ax_b.legend(fontsize=8, loc="upper right")
    for ax in (ax_c, ax_b):
        ax.grid(True, alpha=0.3)
    return ax_c, ax_b


def save_ssm_evaluation_figure(rows, path, bound_rows=None, dpi: int = DPI):
    """:func:`ssm_evaluation` as a PNG at ``path`` (atomically); the path."""
    from pathlib import Path

    from .._atomic import atomic_path

    ax_c, _ = ssm_evaluation(rows, bound_rows)
    path = Path(path)
    with atomic_path(path) as tmp:
        ax_c.figure.savefig(tmp, dpi=dpi)
    return path
