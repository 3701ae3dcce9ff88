"""The outputs of :func:`~elbowroom.validation.replay.validate_run`: ``validation.json``,
``validation.npz``, ``links.csv``, ``links.md`` and the plots (``mesh_distance.png``,
``margin_vs_mesh.png``, ``tracking.png``), each written atomically."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from .._atomic import atomic_path, write_text

__all__ = ["write_outputs"]


def _jsonable(value):
    """``value`` with non-finite floats as None (JSON has no inf: an absent distance)."""
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _savefig(fig, path: Path) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)


def write_outputs(out: Path, result: dict, rows: list[dict], arrays: dict) -> list[str]:
    out.mkdir(parents=True, exist_ok=True)
    files = ["validation.json", "validation.npz"]
    with atomic_path(out / "validation.npz") as tmp, tmp.open("wb") as fh:
        np.savez_compressed(fh, **arrays)
    if rows:
        import csv

        with atomic_path(out / "links.csv") as tmp, tmp.open("w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
        cols = list(rows[0])
        lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
        lines += ["| " + " | ".join(str(r[c]) for c in cols) + " |" for r in rows]
        write_text(out / "links.md", "\n".join(lines) + "\n")
        files += ["links.csv", "links.md"]
    files += _plots(out, result, arrays)
    result["files"] = files
    write_text(out / "validation.json", json.dumps(_jsonable(result), indent=2, allow_nan=False))
    return files


def _plots(out: Path, result: dict, arrays: dict) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ._bullet import LINK_NAMES

    t = arrays["t"]
    files = []
    if "mesh_distance" in arrays:
        per_link = arrays["mesh_distance"].min(axis=2)
        fig, ax = plt.subplots(figsize=(10, 4.5))
        cmap = plt.get_cmap("viridis")
        for li, name in enumerate(LINK_NAMES):
            ax.plot(
                t, per_link[:, li] * 1e3, lw=1.0, color=cmap(li / (len(LINK_NAMES) - 1)), label=name
            )
        ax.axhline(0.0, color="red", lw=1.0)
        thr = result["settings"]["threshold_m"]
        ax.axhline(thr * 1e3, color="red", lw=0.8, ls="--", label=f"{thr * 1e3:g} mm")
        ax.set_xlabel("t (s)")
        ax.set_ylabel("mesh distance to nearest human arm (mm)")
        ax.set_ylim(bottom=min(-20.0, float(per_link.min()) * 1e3 - 10.0), top=600.0)
        ax.set_title(
            f"Link-capsule distance on the URDF robot (capsule radius "
            f"{result['settings']['capsule_radius_m'] * 1e3:g} mm)"
        )
        ax.legend(ncol=5, fontsize=8, loc="upper right")
        fig.tight_layout()
        _savefig(fig, out / "mesh_distance.png")
        plt.close(fig)
        fig, ax = plt.subplots(figsize=(5.5, 5))
        overall = per_link.min(axis=1)
        ax.scatter(arrays["margin"] * 1e3, overall * 1e3, s=5, c=t, cmap="viridis")
        lim = [
            min(arrays["margin"].min(), overall.min()) * 1e3 - 10,
            max(arrays["margin"].max(), overall.max()) * 1e3 + 10,
        ]
        ax.plot(lim, lim, color="grey", lw=0.8, ls=":", label="mesh = margin")
        ax.axhline(0.0, color="red", lw=0.8)
        ax.axvline(0.0, color="black", lw=0.8)
        ax.set_xlabel("safety-volume margin (mm)")
        ax.set_ylabel("mesh distance, all links (mm)")
        ax.set_title("Cones vs meshes (colour: time)")
        ax.legend(fontsize=8)
        fig.tight_layout()
        _savefig(fig, out / "margin_vs_mesh.png")
        plt.close(fig)
        files += ["mesh_distance.png", "margin_vs_mesh.png"]
    fig, axes = plt.subplots(2, 1, figsize=(10, 5.5), sharex=True)
    floor = 1e-9  # log axis floor: errors below 1 nm are shown at 1 nm
    axes[0].semilogy(t, np.maximum(arrays["position_error"], floor), lw=1.0, label="position (m)")
    axes[0].semilogy(t, np.maximum(arrays["rotation_error"], floor), lw=1.0, label="rotation (rad)")
    axes[0].set_ylabel("flange tracking error")
    axes[0].legend(fontsize=8)
    axes[0].set_title("Achieved flange pose vs target on the URDF robot")
    q = arrays["q_commanded"]
    dq = np.zeros_like(q)
    dq[1:] = np.abs(np.diff(q, axis=0)) / result["dt_s"]
    vmax = arrays["max_speed"]
    for j in range(7):
        axes[1].plot(t, dq[:, j] / vmax[j], lw=0.8, label=f"A{j + 1}")
    axes[1].axhline(1.0, color="red", lw=0.8)
    axes[1].set_ylabel("commanded speed / limit")
    axes[1].set_xlabel("t (s)")
    axes[1].legend(ncol=7, fontsize=7)
    fig.tight_layout()
    _savefig(fig, out / "tracking.png")
    plt.close(fig)
    return [*files, "tracking.png"]
