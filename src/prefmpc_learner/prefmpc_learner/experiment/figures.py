"""Figures of the experiment (matplotlib, Agg backend).

`plot_curves` (Fig. 1 and 2 of the paper): per AL iteration, left the mean and right the max
settling time over the evaluation states; the line is the mean over seeds, the band spans the
min..max over seeds; horizontal lines mark reference controllers (mean over seeds).
`plot_test_vs_labels`: test mean settling against the number of labels, one panel per label
noise level, line = mean over seeds, band = its 95% CI.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["plot_curves", "plot_test_vs_labels"]

_PANELS = (
    ("eval_mean", "eval_mean_settling", "mean settling time over evaluation states"),
    ("eval_max", "eval_max_settling", "max settling time over evaluation states"),
)
_STYLES = ("--", ":", "-.")


def _figure(n_panels: int) -> tuple[Figure, Any]:
    import matplotlib

    matplotlib.use("Agg", force=True)
    from matplotlib.figure import Figure

    fig = Figure(figsize=(5.5 * n_panels, 4.2), layout="constrained")
    return fig, fig.subplots(1, n_panels, sharex=True, squeeze=False)[0]


def plot_curves(
    summary: dict[str, Any],
    names: Sequence[str],
    path: str | Path,
    title: str = "",
    refs: dict[str, str] | None = None,
) -> Path:
    """Two panels of runs ``names`` (keys of ``summary["curves"]``); ``refs`` maps a label to
    a controller of ``summary["controllers"]`` drawn as a horizontal line."""
    from matplotlib.ticker import MaxNLocator

    curves = summary["curves"]
    controllers = summary["controllers"]
    n_seeds = max((c["eval_mean_settling"]["n"] for c in controllers.values()), default=0)
    fig, axes = _figure(2)
    for ax, (key, metric, ylabel) in zip(axes, _PANELS, strict=True):
        for i, name in enumerate(names):
            c = curves[name]
            color = f"C{i % 10}"
            ax.plot(c["iteration"], c[key]["mean"], color=color, marker=".", label=name)
            ax.fill_between(c["iteration"], c[key]["min"], c[key]["max"], color=color, alpha=0.12)
        for j, (label, ref) in enumerate((refs or {}).items()):
            value = controllers.get(ref, {}).get(metric, {}).get("mean")
            if value is not None:
                ax.axhline(value, color="k", linestyle=_STYLES[j % 3], linewidth=1.2, label=label)
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_xlabel("AL iteration k")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(f"{title}\nline: mean over {n_seeds} seeds; band: min..max over seeds")
    path = Path(path)
    fig.savefig(path, dpi=110)
    return path


def plot_test_vs_labels(
    summary: dict[str, Any],
    panels: Mapping[str, Sequence[str]],
    path: str | Path,
    refs: dict[str, float] | None = None,
) -> Path:
    """Test mean settling against labels; ``panels`` maps a panel title to its runs, ``refs``
    a label to a level drawn as a horizontal line in every panel."""
    curves = summary["curves"]
    fig, axes = _figure(len(panels))
    for ax, (title, names) in zip(axes, panels.items(), strict=True):
        for i, name in enumerate(names):
            c = curves[name]
            mean = c["test_mean"]["mean"]
            half = [h or 0.0 for h in c["test_mean"]["ci95"]]
            color = f"C{i % 10}"
            ax.plot(c["n_labels"], mean, color=color, marker=".", label=name)
            ax.fill_between(
                c["n_labels"],
                [m - h for m, h in zip(mean, half, strict=True)],
                [m + h for m, h in zip(mean, half, strict=True)],
                color=color,
                alpha=0.12,
            )
        for j, (label, value) in enumerate((refs or {}).items()):
            ax.axhline(value, color="k", linestyle=_STYLES[j % 3], linewidth=1.2, label=label)
        ax.set_title(title)
        ax.set_xlabel("labels")
        ax.set_ylabel("test mean settling time (steps)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("Test mean settling against labels (line: mean over seeds; band: 95% CI)")
    path = Path(path)
    fig.savefig(path, dpi=110)
    return path
