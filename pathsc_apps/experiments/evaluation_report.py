"""Figures (Figs. 4-6 and the allocator ablation), Table I and the results page of a sweep."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from pathsc_apps.experiments.evaluation import METRICS, SweepConfig, mean_ci, summarise

LABELS = {
    "path_sc": "Path-SC (MC-LBC)",
    "deit_sc": "DeiT-SC",
    "mae_sc": "MAE-SC",
    "jpeg_uncoded": "JPEG (QPSK, uncoded)",
    "jpeg_ideal": "JPEG (ideal code)",
    "path_sc_uniform": "Path-SC, uniform δ",
    "path_sc_path_only": "Path-SC, path-only δ",
    "path_sc_oracle": "Path-SC, oracle δ",
}
MAIN = ("deit_sc", "path_sc", "mae_sc", "jpeg_uncoded", "jpeg_ideal")
ABLATION = ("path_sc", "path_sc_uniform", "path_sc_path_only", "path_sc_oracle")
CHANNEL_NAMES = {"awgn": "AWGN", "rayleigh_block": "Rayleigh (block)"}


def write_outputs(rows: list[dict], out: Path, title: str) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    with (out / "runs.csv").open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    summary = summarise(rows)
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    figures = {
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
    table = table_i(summary)
    (out / "table_i.md").write_text(table)
    return summary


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
        axis.set_xlabel("SNR (dB)")
        axis.set_ylabel(ylabel)
        axis.set_title(CHANNEL_NAMES.get(channel, channel))
        if log:
            axis.set_yscale("log")
        axis.grid(alpha=0.3)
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
        "| Method | Data volume (kb) | UGV computation (ms) | End-to-end transmission (ms) "
        "| Total (ms) | Weight error | NT traversals |",
        "|---|---|---|---|---|---|---|",
    ]
    for codec in (*MAIN, *ABLATION[1:]):
        if codec in rows:
            r = rows[codec]
            lines.append(
                f"| {LABELS[codec]} | {r['data_kb']:.1f} | {r['ugv_ms']:.2f} | "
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
        (c for c in ("deit_sc", "path_sc", "mae_sc", "jpeg_uncoded") if c in t),
        key=lambda c: t[c]["weight_error"],
    )
    order_volume = sorted(
        (c for c in ("mae_sc", "path_sc", "deit_sc", "jpeg_uncoded") if c in t),
        key=lambda c: t[c]["data_kb"],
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
