"""Figures (Figs. 4-6 and the allocator ablation), Table I and the results page of a sweep."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from pathsc_apps.experiments.evaluation import (
    METRICS,
    SweepConfig,
    is_budget_row,
    mean_ci,
    summarise,
)

LABELS = {
    "path_sc": "Path-SC (MC-LBC)",
    "deit_sc": "DeiT-SC",
    "mae_sc": "MAE-SC",
    "jpeg": "JPEG q30 (LDPC + QAM)",
    "jpeg_capacity_bound": "JPEG q30 at capacity (upper bound)",
    "avif": "AVIF (LDPC + QAM)",
    "path_sc_uniform": "Path-SC, uniform δ",
    "path_sc_path_only": "Path-SC, path-only δ",
    "path_sc_oracle": "Path-SC, oracle δ",
}
MAIN = ("deit_sc", "path_sc", "mae_sc", "jpeg", "jpeg_capacity_bound")
BUDGET_LABELS = {**LABELS, "jpeg": "JPEG (LDPC + QAM)"}  # fitted to the budget, not q30
BUDGET_CODECS = ("path_sc", "deit_sc", "mae_sc", "jpeg", "avif")
ABLATION = ("path_sc", "path_sc_uniform", "path_sc_path_only", "path_sc_oracle")
CHANNEL_NAMES = {"awgn": "AWGN", "rayleigh_block": "Rayleigh (block)"}


def write_outputs(rows: list[dict], out: Path, title: str) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    with (out / "runs.csv").open("w", newline="") as handle:
        # Budgeted digital runs add their operating points: the union of every row's fields.
        fields = list(dict.fromkeys(key for row in rows for key in row))
        writer = csv.DictWriter(handle, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)
    summary = summarise(rows)
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    budget_rows = [r for r in rows if is_budget_row(r)]
    rows = [r for r in rows if not is_budget_row(r)]
    figures = {
        "budget_weight_error.png": _versus_budget(
            budget_rows, "weight_error", "total weight error"
        ),
        "budget_non_traversable.png": _versus_budget(
            budget_rows, "non_traversable_traversals", "non-traversable traversals", log=False
        ),
        "fig4_weight_error.png": _versus_snr(rows, "weight_error", "total weight error", MAIN),
        "fig5_non_traversable.png": _versus_snr(
            rows, "non_traversable_traversals", "non-traversable traversals", MAIN, log=False
        ),
        "fig6_urban.png": _urban(rows),
        "ablation_allocators.png": _versus_snr(
            rows, "weight_error", "total weight error", ABLATION
        ),
    }
    for name, figure in figures.items():
        if figure is not None:
            figure.savefig(out / name, dpi=90)
    (out / "table_i.md").write_text(table_i(summary))
    (out / "budget_wins.md").write_text(budget_wins(summary))
    return summary


def _versus_budget(rows, metric, ylabel, log=True):
    """One panel per channel (rows) and SNR (columns): the metric against the channel uses
    each codec really spent per map, mean and 95 % CI band over the runs of each budget."""
    if not rows:
        return None
    plt = _plt()
    channels = sorted({r["channel"] for r in rows})
    snrs = sorted({float(r["snr_db"]) for r in rows})
    figure, axes = plt.subplots(
        len(channels), len(snrs), figsize=(4 * len(snrs), 3.4 * len(channels)), squeeze=False
    )
    for i, channel in enumerate(channels):
        for j, snr in enumerate(snrs):
            axis = axes[i][j]
            for codec in BUDGET_CODECS:
                cells = sorted(
                    {
                        int(r["budget"])
                        for r in rows
                        if r["codec"] == codec
                        and r["channel"] == channel
                        and float(r["snr_db"]) == snr
                    }
                )
                if not cells:
                    continue
                runs = [
                    [
                        r
                        for r in rows
                        if r["codec"] == codec
                        and r["channel"] == channel
                        and float(r["snr_db"]) == snr
                        and int(r["budget"]) == b
                    ]
                    for b in cells
                ]
                uses = [np.mean([float(r["channel_uses"]) for r in cell]) / 1e3 for cell in runs]
                stats = [mean_ci(float(r[metric]) for r in cell) for cell in runs]
                means = np.array([st["mean"] for st in stats])
                half = np.array([st["ci95"] for st in stats])
                floor = 1e-1 if log else -np.inf
                (line,) = axis.plot(
                    uses, np.maximum(means, floor), marker="o", label=BUDGET_LABELS[codec]
                )
                axis.fill_between(
                    uses,
                    np.maximum(means - half, floor),
                    np.maximum(means + half, floor),
                    color=line.get_color(),
                    alpha=0.15,
                )
            title = f"{CHANNEL_NAMES.get(channel, channel)}, {snr:g} dB"
            _label(axis, "channel uses per map (k)", ylabel if j == 0 else "", title, log)
    axes[0][0].legend(fontsize=7)
    figure.tight_layout()
    return figure


def _label(axis, xlabel: str, ylabel: str, title: str, log: bool) -> None:
    axis.set_xlabel(xlabel)
    axis.set_ylabel(ylabel)
    axis.set_title(title, fontsize=9)
    if log:
        axis.set_yscale("log")
    axis.grid(alpha=0.3)


def budget_wins(summary: dict) -> str:
    """Per channel, SNR and budget: the codecs that fit, best first by mean weight error,
    with the best one's mean, its margin over the runner-up and both NT traversal means."""
    cells: dict[tuple, list[tuple[str, dict]]] = {}
    for key, stats in summary.get("budget_sweep", {}).items():
        codec, channel, snr, budget = key.split("/")
        cells.setdefault((channel, float(snr), int(budget)), []).append((codec, stats))
    lines = [
        "| Channel | SNR (dB) | Budget (k uses/map) | Best (weight error) | Runner-up | "
        "Runner-up / best | NT traversals (best, runner-up) |",
        "|---|---|---|---|---|---|---|",
    ]
    for (channel, snr, budget), entries in sorted(cells.items()):
        ranked = sorted(entries, key=lambda e: e[1]["weight_error"]["mean"])
        best = ranked[0]
        second = ranked[1] if len(ranked) > 1 else None
        ratio = (
            second[1]["weight_error"]["mean"] / best[1]["weight_error"]["mean"]
            if second and best[1]["weight_error"]["mean"] > 0
            else float("nan")
        )
        lines.append(
            f"| {CHANNEL_NAMES.get(channel, channel)} | {snr:g} | {budget / 1e3:g} | "
            f"{BUDGET_LABELS[best[0]]} ({best[1]['weight_error']['mean']:.0f}) | "
            + (
                f"{BUDGET_LABELS[second[0]]} ({second[1]['weight_error']['mean']:.0f}) | "
                f"{ratio:.2f} | "
                f"{best[1]['non_traversable_traversals']['mean']:.2f}, "
                f"{second[1]['non_traversable_traversals']['mean']:.2f} |"
                if second
                else "- | - | - |"
            )
        )
    return "\n".join(lines) + "\n"


def budget_cells(summary: dict) -> dict[tuple, list[tuple[str, float]]]:
    """(channel, SNR, budget) -> [(codec, mean weight error)], best first."""
    cells: dict[tuple, list[tuple[str, float]]] = {}
    for key, stats in summary.get("budget_sweep", {}).items():
        codec, channel, snr, budget = key.split("/")
        cells.setdefault((channel, float(snr), int(budget)), []).append(
            (codec, stats["weight_error"]["mean"])
        )
    return {key: sorted(entries, key=lambda e: e[1]) for key, entries in sorted(cells.items())}


def budget_win_lines(summary: dict) -> list[str]:
    """Per channel and SNR: which codec wins which budgets, and the semantic-vs-digital
    margin (best semantic codec's mean over the best digital one's, per budget)."""
    by_condition: dict[tuple, list[tuple[int, list[tuple[str, float]]]]] = {}
    for (channel, snr, budget), ranked in budget_cells(summary).items():
        by_condition.setdefault((channel, snr), []).append((budget, ranked))
    lines = []
    for (channel, snr), cells in sorted(by_condition.items()):
        winners: dict[str, list[str]] = {}
        margins = []
        for budget, ranked in cells:
            winners.setdefault(BUDGET_LABELS[ranked[0][0]], []).append(f"{budget / 1e3:g} k")
            semantic = [e for c, e in ranked if c in ("path_sc", "deit_sc", "mae_sc")]
            digital = [e for c, e in ranked if c in ("jpeg", "avif")]
            if semantic and digital and min(digital) > 0:
                margins.append(f"{budget / 1e3:g} k: {min(semantic) / min(digital):.2g}")
        won = "; ".join(f"{name} at {', '.join(b)}" for name, b in winners.items())
        ratio = f" Best semantic / best digital mean: {', '.join(margins)}." if margins else ""
        lines.append(f"- {CHANNEL_NAMES.get(channel, channel)}, {snr:g} dB: {won}.{ratio}")
    return lines


def budget_win_counts(summary: dict) -> dict[str, int]:
    """How many (channel, SNR, budget) cells each codec wins by mean weight error."""
    counts: dict[str, int] = {}
    for line in budget_wins(summary).splitlines()[2:]:
        best = line.split("|")[4].strip()
        counts[best.rsplit(" (", 1)[0]] = counts.get(best.rsplit(" (", 1)[0], 0) + 1
    return counts


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _versus_snr(rows, metric, ylabel, codecs, log=True):
    plt = _plt()
    channels = sorted({r["channel"] for r in rows})
    present = [c for c in codecs if any(r["codec"] == c for r in rows)]
    if not present:
        return None
    figure, axes = plt.subplots(1, len(channels), figsize=(6 * len(channels), 4.2), squeeze=False)
    for axis, channel in zip(axes[0], channels, strict=True):
        for codec in present:
            snrs = sorted({r["snr_db"] for r in rows if r["codec"] == codec})
            stats = [
                mean_ci(
                    r[metric]
                    for r in rows
                    if r["codec"] == codec and r["channel"] == channel and r["snr_db"] == s
                )
                for s in snrs
            ]
            means = np.array([s["mean"] for s in stats])
            half = np.array([s["ci95"] for s in stats])
            # Log axis: the lower whisker stops above zero (the 95 % CI of a heavy-tailed mean
            # can reach below it; summary.json holds the exact intervals).
            lower = np.minimum(half, 0.9 * means) if log else half
            axis.errorbar(
                snrs,
                np.maximum(means, 1e-2) if log else means,
                yerr=[lower, half],
                marker="o",
                capsize=3,
                label=LABELS[codec],
            )
        _label(axis, "SNR (dB)", ylabel, CHANNEL_NAMES.get(channel, channel), log)
    axes[0][0].legend(fontsize=8)
    figure.tight_layout()
    return figure


def _urban(rows):
    plt = _plt()
    channels = sorted({r["channel"] for r in rows})
    present = [c for c in MAIN if any(r["codec"] == c for r in rows)]
    figure, axis = plt.subplots(figsize=(9, 4.2))
    width = 0.8 / max(1, 2 * len(channels))
    positions = np.arange(len(present))
    slot = 0
    for channel in channels:
        for subset in ("all", "urban"):
            stats = [
                mean_ci(
                    r["weight_error"]
                    for r in rows
                    if r["codec"] == c
                    and r["channel"] == channel
                    and (subset == "all" or r["kind"] == "urban")
                )
                for c in present
            ]
            means = np.array([s["mean"] for s in stats])
            half = np.array([s["ci95"] for s in stats])
            axis.bar(
                positions + slot * width,
                np.maximum(means, 1e-2),
                width,
                yerr=[np.minimum(half, 0.9 * means), half],
                capsize=2,
                label=f"{CHANNEL_NAMES.get(channel, channel)}, "
                f"{'all maps' if subset == 'all' else 'urban subset'}",
            )
            slot += 1
    axis.set_xticks(positions + width * (slot - 1) / 2, [LABELS[c] for c in present], fontsize=8)
    axis.set_ylabel("total weight error (mean over SNRs)")
    axis.set_yscale("log")
    axis.legend(fontsize=8)
    figure.tight_layout()
    return figure


def table_i(summary: dict) -> str:
    rows = summary["table_i_awgn_12db"]
    lines = [
        "| Method | Data volume (kb) | Channel uses (k/map) | Airtime (ms) "
        "| UGV computation (ms) | End-to-end transmission (ms) "
        "| Total (ms) | Weight error | NT traversals |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for codec in (*MAIN, *ABLATION[1:]):
        if codec in rows:
            r = rows[codec]
            lines.append(
                f"| {LABELS[codec]} | {r['data_kb']:.1f} | {r['channel_uses'] / 1e3:.1f} | "
                f"{r['airtime_ms']:.2f} | {r['ugv_ms']:.2f} | "
                f"{r['end_to_end_ms']:.2f} | {r['total_ms']:.2f} | "
                f"{r['weight_error']:.1f} | {r['non_traversable_traversals']:.2f} |"
            )
    return "\n".join(lines) + "\n"


def check_goals(summary: dict) -> list[str]:
    """The issue's goals at 12 dB AWGN on the held-out maps, stated as measured."""
    t = summary["table_i_awgn_12db"]
    lines = []
    if {"path_sc", "deit_sc", "mae_sc"} <= t.keys():
        volume = t["path_sc"]["data_kb"] / t["deit_sc"]["data_kb"]
        error = (
            t["path_sc"]["weight_error"] / t["deit_sc"]["weight_error"]
            if t["deit_sc"]["weight_error"] > 0
            else float("inf")
        )
        lines.append(
            f"Path-SC data volume / DeiT-SC = {volume:.3f} (goal ≤ 0.50): "
            f"{'met' if volume <= 0.5 else 'missed'}"
        )
        lines.append(
            f"Path-SC weight error / DeiT-SC = {error:.3f} (goal ≤ 1.10): "
            f"{'met' if error <= 1.1 else 'missed'}"
        )
        lines.append(
            f"Path-SC weight error {t['path_sc']['weight_error']:.1f} vs MAE-SC "
            f"{t['mae_sc']['weight_error']:.1f} (goal: below): "
            f"{'met' if t['path_sc']['weight_error'] < t['mae_sc']['weight_error'] else 'missed'}"
        )
        lines.append(
            f"Path-SC UGV computation {t['path_sc']['ugv_ms']:.1f} ms (goal ≤ 30 ms): "
            f"{'met' if t['path_sc']['ugv_ms'] <= 30 else 'missed'}"
        )
    if {"path_sc", "path_sc_uniform"} <= t.keys():
        better = t["path_sc"]["weight_error"] < t["path_sc_uniform"]["weight_error"]
        lines.append(
            f"MC-LBC weight error {t['path_sc']['weight_error']:.1f} vs uniform δ at "
            f"the same mean {t['path_sc_uniform']['weight_error']:.1f}: "
            f"{'better' if better else 'not better'}"
        )
    return lines


__all__ = ["METRICS", "check_goals", "table_i", "write_outputs"]


def results_page(
    summary: dict, out: Path, config: SweepConfig, ros: dict | None, discussion: Path
) -> str:
    """docs/results.md from this run's summary, tables and figures."""
    t = summary["table_i_awgn_12db"]
    order_error = sorted(
        (c for c in ("deit_sc", "path_sc", "mae_sc", "jpeg") if c in t),
        key=lambda c: t[c]["weight_error"],
    )
    order_volume = sorted(
        (c for c in ("mae_sc", "path_sc", "deit_sc", "jpeg") if c in t),
        key=lambda c: t[c]["data_kb"],
    )
    order_uses = sorted(
        (c for c in ("mae_sc", "path_sc", "deit_sc", "jpeg") if c in t),
        key=lambda c: t[c]["channel_uses"],
    )
    figures = "\n".join(
        f"![{name}](results/{name})"
        for name in (
            "fig4_weight_error.png",
            "fig5_non_traversable.png",
            "fig6_urban.png",
            "ablation_allocators.png",
        )
    )
    budget_figures = "\n".join(
        f"![{name}](results/{name})"
        for name in ("budget_weight_error.png", "budget_non_traversable.png")
    )
    wins = budget_win_counts(summary)
    maps = ", ".join(spec.label for spec in config.maps)
    lines = [
        "# Results",
        "",
        "Generated by `scripts/evaluate.py --results-page` from a full default run: "
        f"{summary['runs']} runs over maps {maps}; SNR {list(config.snrs)} dB, channels "
        f"{list(config.channels)}, {config.pairs} start/goal pairs per map, Path-SC closed "
        f"over {config.epochs} epochs. All weights are evaluated on the original map's graph.",
        "",
        "## Table I (AWGN, 12 dB)",
        "",
        (out / "table_i.md").read_text(),
        "## Goals",
        "",
        *[f"- {line}" for line in check_goals(summary)],
        "",
        "## Orderings",
        "",
        f"- weight error, measured (low to high): {' < '.join(order_error)}; paper: "
        "deit_sc ≤ path_sc < mae_sc < jpeg",
        f"- data volume, measured (low to high): {' < '.join(order_volume)}; paper: "
        "mae_sc < path_sc < deit_sc < jpeg",
        f"- channel uses, measured (low to high): {' < '.join(order_uses)}",
        "",
        "## Equal channel-use budgets",
        "",
        "Every codec fitted to each budget (complex channel uses per map) at each channel and "
        f"SNR: budgets {list(config.budgets)}; Path-SC by its allocator's mean δ, MAE-SC by its "
        "keep ratio, DeiT-SC only where its full cost fits, JPEG and AVIF by resolution and "
        "quality at link adaptation's MCS. Cells won by mean weight error, per codec: "
        + ", ".join(f"{name} {count}" for name, count in sorted(wins.items()))
        + ". The best codec of each cell, and by how much (from `summary.json`, "
        "`budget_sweep`):",
        "",
        *budget_win_lines(summary),
        "",
        (out / "budget_wins.md").read_text(),
        budget_figures,
        "",
        "## Figures",
        "",
        figures,
        "",
    ]
    if ros is not None:
        lines += [
            "## ROS check",
            "",
            f"`--ros`: the ROS system and the direct pipeline "
            f"{'agree' if ros['equal'] else 'DISAGREE'} on {len(ros['epochs'])} epochs "
            f"({ros['codec']}, {ros['channel']} {ros['snr_db']} dB).",
            "",
        ]
    if discussion.exists():
        lines += [discussion.read_text()]
    return "\n".join(lines)
