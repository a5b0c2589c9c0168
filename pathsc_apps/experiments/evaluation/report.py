"""What a sweep writes: runs.csv, summary.json, the figures, Table I and the results page.

Everything here reads the summary (:mod:`pathsc_apps.experiments.evaluation.summary`): the
figures draw its means, medians and map-bootstrap intervals, and every number and every
sentence that carries a number on the results page is formatted from it, so the page cannot
drift from the data it describes.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from pathsc_apps.experiments.evaluation import variants as registry
from pathsc_apps.experiments.evaluation.summary import TABLE_I_CONDITION, summarise
from pathsc_apps.experiments.evaluation.variants import BUDGET_CODECS


def main_order() -> tuple[str, ...]:
    """The main variants as tables and figures list them: the paper's reference first,
    then the registry's order."""
    return ("deit_sc", *(name for name in registry.main() if name != "deit_sc"))


CHANNEL_NAMES = {"awgn": "AWGN", "rayleigh_block": "Rayleigh (block)"}
FIGURES = (
    "fig4_weight_error.png",
    "fig5_non_traversable.png",
    "fig6_urban.png",
    "ablation_allocators.png",
    "claims_forest.png",
    "crossing_anatomy.png",
)
BUDGET_FIGURES = ("budget_weight_error.png", "budget_non_traversable.png")


def write_outputs(rows: list[dict], out: Path, sweep: dict | None = None) -> dict:
    """runs.csv, summary.json, the figures and the tables of a sweep; returns the summary."""
    out.mkdir(parents=True, exist_ok=True)
    with (out / "runs.csv").open("w", newline="") as handle:
        # Budgeted digital runs add their operating points: the union of every row's fields.
        fields = list(dict.fromkeys(key for row in rows for key in row))
        writer = csv.DictWriter(handle, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)
    summary = summarise(rows, sweep)
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    write_figures(summary, out)
    (out / "table_i.md").write_text(table_i(summary))
    (out / "budget_cells.md").write_text(budget_table(summary))
    (out / "claims.md").write_text(claims_table(summary))
    return summary


def write_figures(summary: dict, out: Path) -> None:
    figures = {
        "fig4_weight_error.png": _versus_snr(
            summary, "weight_error", "total weight error", main_order()
        ),
        "fig5_non_traversable.png": _versus_snr(
            summary,
            "non_traversable_traversals",
            "non-traversable traversals",
            main_order(),
            log=False,
        ),
        "fig6_urban.png": _urban(summary),
        "ablation_allocators.png": _ablation(summary),
        "claims_forest.png": _forest(summary),
        "crossing_anatomy.png": _crossings(summary),
        "budget_weight_error.png": _versus_budget(summary, "weight_error", "total weight error"),
        "budget_non_traversable.png": _versus_budget(
            summary, "non_traversable_traversals", "non-traversable traversals", log=False
        ),
    }
    plt = _plt()
    for name, figure in figures.items():
        if figure is not None:
            figure.savefig(out / name, dpi=90, bbox_inches="tight")
            plt.close(figure)


# -- reading the summary -----------------------------------------------------------------


def _cells(summary: dict, section: str = "by_condition") -> dict[tuple, dict]:
    """(codec, channel, snr[, budget]) -> the cell's statistics."""
    cells = {}
    for key, stats in summary.get(section, {}).items():
        parts = key.split("/")
        cells[(parts[0], parts[1], float(parts[2]), *(int(p) for p in parts[3:]))] = stats
    return cells


def _fmt(value: float | None, digits: int = 1) -> str:
    if value is None:
        return "-"
    if abs(value) >= 1e3:
        return f"{value:,.0f}"
    return f"{value:.{digits}f}"


def _interval(stats: dict, digits: int = 1) -> str:
    return f"[{_fmt(stats['ci_low'], digits)}, {_fmt(stats['ci_high'], digits)}]"


def _condition(channel: str, snr: float) -> str:
    return f"{CHANNEL_NAMES.get(channel, channel)} {snr:g} dB"


def _p_phrase(value: float) -> str:
    """ "= 0.03" or "< 0.0001", to follow a "p"."""
    return f"= {value:.2g}" if value >= 1e-4 else "< 0.0001"


def _spread(stats: dict) -> str:
    """A cell's "mean [95 % CI] | median | 90th percentile" columns."""
    return (
        f"{_fmt(stats['mean'])} {_interval(stats)} | {_fmt(stats['median'])} | {_fmt(stats['p90'])}"
    )


def _p(value: float | None) -> str:
    if value is None:
        return "-"
    return f"{value:.2g}" if value >= 1e-4 else "< 0.0001"


# -- figures -----------------------------------------------------------------------------


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _errorbar(axis, x, stats: list[dict], label: str, log: bool, colour=None) -> None:
    """Means (solid, with 95 % CI whiskers) and medians (dotted) of the cells at ``x``."""
    means = np.array([s["mean"] for s in stats], float)
    low = np.array([s["ci_low"] for s in stats], float)
    high = np.array([s["ci_high"] for s in stats], float)
    floor = 1e-1 if log else -np.inf
    shown = np.maximum(means, floor)
    container = axis.errorbar(
        x,
        shown,
        yerr=[shown - np.maximum(low, floor), np.maximum(high, floor) - shown],
        marker="o",
        capsize=3,
        label=label,
        color=colour,
    )
    medians = np.maximum(np.array([s["median"] for s in stats], float), floor)
    axis.plot(x, medians, linestyle=":", marker="x", color=container.lines[0].get_color())


def _label(axis, xlabel: str, ylabel: str, title: str, log: bool) -> None:
    axis.set_xlabel(xlabel)
    axis.set_ylabel(ylabel)
    axis.set_title(title, fontsize=9)
    if log:
        axis.set_yscale("log")
    axis.grid(alpha=0.3)


def _versus_snr(summary: dict, metric: str, ylabel: str, codecs, log: bool = True):
    """Per channel: the metric against SNR, mean (solid) with its map-bootstrap 95 % band and
    median (dotted), for every codec with at least two SNRs on that channel."""
    cells = _cells(summary)
    snrs_of = {ch: {k[2] for k in cells if k[1] == ch} for ch in {k[1] for k in cells}}
    channels = sorted(ch for ch, snrs in snrs_of.items() if len(snrs) >= 2)
    if not channels:
        return None
    plt = _plt()
    figure, axes = plt.subplots(1, len(channels), figsize=(6 * len(channels), 4.2), squeeze=False)
    # A fixed colour per codec, the same on every panel: tab20's ten hues, then their light
    # shades, as there are over ten codecs
    palette = plt.get_cmap("tab20").colors
    colours = dict(zip(codecs, palette[0::2] + palette[1::2], strict=False))
    for axis, channel in zip(axes[0], channels, strict=True):
        for codec in codecs:
            snrs = sorted(k[2] for k in cells if k[0] == codec and k[1] == channel)
            if len(snrs) < 2:
                continue
            stats = [cells[(codec, channel, s)][metric] for s in snrs]
            _errorbar(axis, snrs, stats, registry.labels()[codec], log, colours[codec])
        _label(axis, "SNR (dB)", ylabel, CHANNEL_NAMES.get(channel, channel), log)
        if axis.get_legend_handles_labels()[0]:
            axis.legend(fontsize=7)
    figure.suptitle("solid: mean with 95 % map-bootstrap CI; dotted: median", fontsize=8)
    figure.tight_layout()
    return figure


def _bars(axis, names: list[str], stats: list[dict], log: bool = True) -> None:
    means = np.array([s["mean"] for s in stats], float)
    low = means - np.array([s["ci_low"] for s in stats], float)
    high = np.array([s["ci_high"] for s in stats], float) - means
    positions = np.arange(len(names))
    floor = 1e-1 if log else 0.0
    axis.bar(
        positions,
        np.maximum(means, floor),
        yerr=[np.minimum(low, means - floor), high],
        capsize=3,
        color="tab:blue",
        alpha=0.7,
    )
    axis.plot(positions, np.maximum([s["median"] for s in stats], floor), "kx", label="median")
    axis.set_xticks(positions, names, fontsize=7, rotation=20, ha="right")
    if log:
        axis.set_yscale("log")
    axis.grid(alpha=0.3, axis="y")


def _crossings(summary: dict):
    """Per map group at Table I's condition: for each codec, the share of the original's
    obstacles its planning maps read as open (whole map, and the tiles its route crosses)
    beside the share of its runs whose route crosses one."""
    groups = summary.get("by_map_group_awgn_12db", {})
    order = ("synthetic", "synthetic_grey", "real", "real_grey")
    groups = {
        name: groups[name]["crossings"]
        for name in sorted(groups, key=lambda g: (order.index(g) if g in order else 4, g))
        if "crossings" in groups[name]
    }
    if not groups:
        return None
    plt = _plt()
    figure, axes = plt.subplots(
        1, len(groups), figsize=(4.2 * len(groups), 3.8), squeeze=False, sharey=True
    )
    measures = (
        ("blocked_read_open", "obstacles read open (map)"),
        ("blocked_read_open_route_tiles", "obstacles read open (route's tiles)"),
        ("crossing_share", "runs crossing an obstacle"),
    )
    for axis, (group, by_codec) in zip(axes[0], groups.items(), strict=True):
        codecs = [c for c in registry.labels() if c in by_codec]
        positions = np.arange(len(codecs))
        width = 0.8 / len(measures)
        for index, (key, label) in enumerate(measures):
            values = [by_codec[c][key] for c in codecs]
            axis.bar(
                positions + (index - 1) * width,
                [np.nan if v is None else v for v in values],
                width,
                label=label,
            )
        axis.set_xticks(
            positions, [registry.labels()[c] for c in codecs], fontsize=7, rotation=25, ha="right"
        )
        axis.set_title(group.replace("_", ", "), fontsize=9)
        axis.set_ylim(0, 1)
        axis.grid(alpha=0.3, axis="y")
    axes[0][0].set_ylabel("share")
    axes[0][0].legend(fontsize=7)
    figure.suptitle(f"{_condition(*TABLE_I_CONDITION)}: what the received maps lost", fontsize=8)
    figure.tight_layout()
    return figure


def _ablation(summary: dict):
    """MC-LBC against the other allocators at the same mean δ, per condition they ran at."""
    cells = _cells(summary)
    conditions = sorted({(k[1], k[2]) for k in cells if k[0] == "path_sc_uniform"})
    if not conditions:
        return None
    plt = _plt()
    figure, axes = plt.subplots(1, len(conditions), figsize=(5 * len(conditions), 4), squeeze=False)
    for axis, (channel, snr) in zip(axes[0], conditions, strict=True):
        present = [c for c in ("path_sc", *registry.ablations()) if (c, channel, snr) in cells]
        _bars(
            axis,
            [registry.labels()[c] for c in present],
            [cells[(c, channel, snr)]["weight_error"] for c in present],
        )
        axis.set_title(_condition(channel, snr), fontsize=9)
        axis.set_ylabel("total weight error")
    axes[0][0].legend(fontsize=7)
    figure.tight_layout()
    return figure


def _urban(summary: dict):
    stats = summary.get("fig6_weight_error", {})
    if not stats:
        return None
    plt = _plt()
    keys = [k for k in stats if k.split("/")[2] in main_order()]
    figure, axis = plt.subplots(figsize=(10, 4.2))
    _bars(
        axis,
        [k.replace("rayleigh_block", "Rayleigh").replace("/", " ") for k in keys],
        [stats[k] for k in keys],
    )
    axis.set_ylabel("total weight error (all conditions)")
    axis.legend(fontsize=7)
    figure.tight_layout()
    return figure


def _forest(summary: dict):
    """Every tested weight-error claim: the mean paired difference (codec − baseline) over
    (map, pair) units with its map-bootstrap 95 % CI; left of zero, the codec is better."""
    claims = [
        c
        for c in summary.get("claims", [])
        if c.get("p_value") is not None and c["metric"] == "weight_error"
    ]
    if not claims:
        return None
    plt = _plt()
    figure, axis = plt.subplots(figsize=(9, 0.32 * len(claims) + 1.2))
    for row, claim in enumerate(claims):
        colour = "tab:green" if claim["supported"] else "tab:red"
        mean = claim["mean_difference"]
        axis.errorbar(
            [mean],
            [row],
            xerr=[[mean - claim["difference_ci_low"]], [claim["difference_ci_high"] - mean]],
            fmt="o",
            color=colour,
            capsize=3,
        )
    axis.set_yticks(range(len(claims)), [_claim_label(c) for c in claims], fontsize=7)
    axis.axvline(0.0, color="black", linewidth=0.8)
    axis.set_xscale("symlog", linthresh=10.0)
    axis.invert_yaxis()
    axis.set_xlabel(f"mean paired difference of {claims[0]['metric']} (codec − baseline)")
    axis.set_title("green: supported (Holm-adjusted one-sided Wilcoxon); red: not", fontsize=8)
    axis.grid(alpha=0.3, axis="x")
    figure.tight_layout()
    return figure


def _claim_label(claim: dict) -> str:
    where = _condition(claim["channel"], claim["snr_db"])
    if claim["budget"] is not None:
        where += f", {claim['budget'] / 1e3:g} k uses"
    return f"{claim['key']} ({where})"


def _versus_budget(summary: dict, metric: str, ylabel: str, log: bool = True):
    """Per channel and SNR of the budget sweep: each codec's metric against the channel uses
    it really spent per map, mean with its 95 % map-bootstrap CI and median."""
    cells = _cells(summary, "budget_sweep")
    conditions = sorted({(k[1], k[2]) for k in cells})
    if not conditions:
        return None
    plt = _plt()
    figure, axes = plt.subplots(
        1, len(conditions), figsize=(5.5 * len(conditions), 4), squeeze=False
    )
    for axis, (channel, snr) in zip(axes[0], conditions, strict=True):
        for codec in BUDGET_CODECS:
            budgets = sorted(k[3] for k in cells if k[:3] == (codec, channel, snr))
            if not budgets:
                continue
            stats = [cells[(codec, channel, snr, b)] for b in budgets]
            uses = [s["channel_uses"]["mean"] / 1e3 for s in stats]
            _errorbar(axis, uses, [s[metric] for s in stats], registry.budget_labels()[codec], log)
        _label(axis, "channel uses per map (k)", ylabel, _condition(channel, snr), log)
        axis.legend(fontsize=7)
    figure.tight_layout()
    return figure


# -- tables ------------------------------------------------------------------------------


def table_i(summary: dict) -> str:
    """Table I at 12 dB AWGN: costs, timings and the weight error with its spread."""
    rows = summary["table_i_awgn_12db"]
    lines = [
        "| Method | Data volume (kb) | Channel uses (k/map) | Airtime (ms) "
        "| UGV computation (ms) | MC-LBC window (share of the map) "
        "| End-to-end transmission (ms) | Total (ms) "
        "| Weight error: mean [95 % CI] | median | 90th pct | NT traversals (mean) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for codec in (*main_order(), *registry.ablations()):
        if codec in rows:
            r = rows[codec]
            error = r["weight_error"]
            window = r.get("window_share") or {}  # only where MC-LBC ran
            lines.append(
                f"| {registry.labels()[codec]} | {_fmt(r['data_kb']['mean'])} "
                f"| {_fmt(r['channel_uses']['mean'] / 1e3)} "
                f"| {_fmt(r['airtime_ms']['mean'], 2)} | {_fmt(r['ugv_ms']['mean'], 2)} "
                f"| {_fmt(window.get('mean'), 2)} "
                f"| {_fmt(r['end_to_end_ms']['mean'], 2)} | {_fmt(r['total_ms']['mean'], 2)} "
                f"| {_spread(error)} | {_fmt(r['non_traversable_traversals']['mean'], 2)} |"
            )
    return "\n".join(lines) + "\n"


def condition_table(summary: dict) -> str:
    """Every main cell: weight error mean [CI], median, 90th percentile, NT traversals."""
    lines = [
        "| Condition | Method | Maps | Runs | Weight error: mean [95 % CI] | median "
        "| 90th pct | NT traversals: mean [95 % CI] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    cells = _cells(summary)
    for channel, snr in sorted({(k[1], k[2]) for k in cells}):
        for codec in (*main_order(), *registry.ablations()):
            stats = cells.get((codec, channel, snr))
            if stats is None:
                continue
            error, nt = stats["weight_error"], stats["non_traversable_traversals"]
            lines.append(
                f"| {_condition(channel, snr)} | {registry.labels()[codec]} | {error['maps']} "
                f"| {error['runs']} | {_spread(error)} | {_fmt(nt['mean'], 2)} {_interval(nt, 2)} |"
            )
    return "\n".join(lines) + "\n"


def budget_table(summary: dict) -> str:
    """Every budget cell, best codec (by mean weight error) first."""
    cells = _cells(summary, "budget_sweep")
    lines = [
        "| Condition | Budget (k uses/map) | Method | Uses spent (k, mean) "
        "| Weight error: mean [95 % CI] | median | 90th pct | NT traversals (mean) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for channel, snr, budget in sorted({(k[1], k[2], k[3]) for k in cells}):
        entries = sorted(
            ((k[0], v) for k, v in cells.items() if k[1:] == (channel, snr, budget)),
            key=lambda e: e[1]["weight_error"]["mean"],
        )
        for codec, stats in entries:
            lines.append(
                f"| {_condition(channel, snr)} | {budget / 1e3:g} "
                f"| {registry.budget_labels()[codec]} "
                f"| {_fmt(stats['channel_uses']['mean'] / 1e3)} | {_spread(stats['weight_error'])} "
                f"| {_fmt(stats['non_traversable_traversals']['mean'], 2)} |"
            )
    return "\n".join(lines) + "\n"


def claims_table(summary: dict) -> str:
    lines = [
        "| Claim | Source | Condition | Maps (units) | Codec mean | Baseline mean "
        "| Ratio of means | Median difference | Mean difference [95 % CI] "
        "| Wins / losses / ties | p (one-sided) | p (Holm) | Verdict |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for claim in summary.get("claims", []):
        if claim.get("p_value") is None:
            continue
        where = _condition(claim["channel"], claim["snr_db"])
        if claim["budget"] is not None:
            where += f", {claim['budget'] / 1e3:g} k uses/map"
        lines.append(
            f"| {claim['statement']} | {claim['source']} | {where} "
            f"| {claim['maps']} ({claim['units']}) | {_fmt(claim['mean_a'])} "
            f"| {_fmt(claim['mean_b'])} | {claim['ratio_of_means']:.2f} "
            f"| {_fmt(claim['median_difference'])} | {_fmt(claim['mean_difference'])} "
            f"[{_fmt(claim['difference_ci_low'])}, {_fmt(claim['difference_ci_high'])}] "
            f"| {claim['wins']} / {claim['losses']} / {claim['ties']} "
            f"| {_p(claim['p_value'])} | {_p(claim['p_holm'])} "
            f"| {'supported' if claim['supported'] else 'not supported'} |"
        )
    return "\n".join(lines) + "\n"


# -- the page ----------------------------------------------------------------------------


def claim_sentences(summary: dict) -> list[str]:
    """One sentence per tested claim: supported or not, and by how much."""
    sentences = []
    for claim in summary.get("claims", []):
        if claim.get("p_value") is None:
            continue
        where = _condition(claim["channel"], claim["snr_db"])
        if claim["budget"] is not None:
            where += f" at {claim['budget'] / 1e3:g} k channel uses per map"
        verdict = "**supported**" if claim["supported"] else "**not supported**"
        if claim["margin"] == 1.0:
            counted = f"better in {claim['wins']} of {claim['units']} (map, pair) units"
            counted += f", worse in {claim['losses']}"
        else:
            counted = f"within the margin in {claim['wins']} of {claim['units']} (map, pair) "
            counted += f"units, outside it in {claim['losses']}"
        sentences.append(
            f"- {claim['statement']}, {where}: {verdict}. Codec mean "
            f"{_fmt(claim['mean_a'])} against {_fmt(claim['mean_b'])} "
            f"(ratio {claim['ratio_of_means']:.2f}, median difference "
            f"{_fmt(claim['median_difference'])}); {counted}; "
            f"Holm-adjusted p {_p_phrase(claim['p_holm'])} over {claim['maps']} maps."
        )
    return sentences


def paper_claim_lines(summary: dict) -> list[str]:
    """Per claim of the paper: at how many of the conditions it was tested on it holds, and
    the range of its ratio of means there."""
    by_key: dict[str, list[dict]] = {}
    for claim in summary.get("claims", []):
        if claim["source"] == "paper" and claim.get("p_value") is not None:
            by_key.setdefault(claim["key"], []).append(claim)
    lines = []
    for tests in by_key.values():
        held = [_condition(c["channel"], c["snr_db"]) for c in tests if c["supported"]]
        ratios = [c["ratio_of_means"] for c in tests]
        where = f" ({', '.join(held)})" if held else ""
        lines.append(
            f"- {tests[0]['statement']}: supported at {len(held)} of {len(tests)} "
            f"condition{'s' if len(tests) > 1 else ''}{where}; ratio of means "
            + (
                f"{ratios[0]:.2f}."
                if len(ratios) == 1
                else f"{min(ratios):.2f} to {max(ratios):.2f}."
            )
        )
    return lines


def _sweep_sentence(summary: dict) -> str:
    sweep = summary.get("sweep", {})
    kinds = ", ".join(f"{count} {kind}" for kind, count in sweep.get("maps_by_kind", {}).items())
    conditions = ", ".join(_condition(c, s) for c, s in sweep.get("conditions", []))
    detail = ", ".join(_condition(c, s) for c, s in sweep.get("ablation_conditions", []))
    jpeg = ", ".join(_condition(c, s) for c, s in sweep.get("jpeg_conditions", []))
    budgets = ", ".join(_condition(c, s) for c, s in sweep.get("budget_conditions", []))
    amounts = ", ".join(f"{b / 1e3:g} k" for b in sweep.get("budgets", []))
    return (
        f"{summary['runs']:,} runs on {summary['maps']} held-out maps ({kinds}), "
        f"{sweep.get('pairs', '?')} start/goal pairs per map ({summary['pair_units']} "
        f"(map, pair) units), Path-SC closed over {sweep.get('epochs', '?')} epochs. "
        f"Main variants at {conditions}; the allocator ablations at {detail or 'none'}; the "
        f"coded JPEG q30 at {jpeg or 'none'}; the equal-budget sweep ({amounts} channel uses "
        f"per map) at {budgets or 'none'}."
    )


def results_page(summary: dict, discussion: Path) -> str:
    """docs/results.md, written from ``summary`` alone (the ROS check's result included),
    and the hand-written ``discussion``, which quotes no figure."""
    ros = summary.get("ros_check")
    supported = [c for c in summary["claims"] if c["supported"]]
    paper = [c for c in summary["claims"] if c["source"] == "paper" and c["p_value"] is not None]
    paper_supported = [c for c in paper if c["supported"]]
    lines = [
        "# Results",
        "",
        "Generated by `scripts/evaluate.py --results-page` from `docs/results/summary.json`; "
        "every number on this page is formatted from that file. " + _sweep_sentence(summary),
        "",
        "**Statistics.** The map is the independent unit: a cell's 95 % interval is a "
        "bootstrap that resamples maps with all their runs; every claim is a one-sided "
        "Wilcoxon signed-rank test on the per-map mean of the paired differences "
        "(same map, same pair, same channel draws), Holm-adjusted over all "
        f"{summary['claims_tested']} claims; a claim is supported when its adjusted p is "
        f"below {summary['alpha']:g}. Wins and losses count (map, pair) units.",
        "",
        "## Which claims hold",
        "",
        f"{len(supported)} of {summary['claims_tested']} claims are supported; of the "
        f"paper's, {len(paper_supported)} of {len(paper)}. The paper's claims:",
        "",
        *paper_claim_lines(summary),
        "",
        "Every test, condition by condition:",
        "",
        *claim_sentences(summary),
        "",
        "![claims](results/claims_forest.png)",
        "",
        claims_table(summary),
        "## Table I (AWGN, 12 dB)",
        "",
        "UGV computation is what the UGV did in the last epoch of each run's closed loop (decode, "
        "stitch, traversability, graph, Dijkstra and, for Path-SC, MC-LBC), as the sweep "
        "timed it; the window column is that epoch's MC-LBC window as a share of "
        "the map's vertices (an offline pass counts as the whole map).",
        "",
        table_i(summary),
        "## Every condition",
        "",
        condition_table(summary),
        "## Equal channel-use budgets",
        "",
        "Every codec fitted to the budget (complex channel uses per map): Path-SC by its "
        "allocator's mean δ, MAE-SC by its keep ratio, DeiT-SC only where its full cost "
        "fits, JPEG and AVIF by resolution and quality (rate control) at link adaptation's "
        "MCS. Rows are sorted by mean weight error, an order of presentation and not a "
        "finding: the tested comparisons are the claims above.",
        "",
        budget_table(summary),
        *(f"![{name}](results/{name})" for name in BUDGET_FIGURES),
        "",
        "## Figures",
        "",
        *(f"![{name}](results/{name})" for name in FIGURES if name != "claims_forest.png"),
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
