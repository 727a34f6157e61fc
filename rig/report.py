"""What a run leaves behind: a metrics table on the terminal, JSON, plots, an HTML page."""

import html
import json
from pathlib import Path

from rich.console import Console
from rich.table import Table


def fmt(value) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, list):
        return " ".join(fmt(v) for v in value)
    return str(value)


def flatten(metrics: dict, prefix: str = "") -> dict:
    """`{"a": {"b": 1}}` -> `{"a.b": 1}`: one row per metric."""
    rows = {}
    for key, value in metrics.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            rows.update(flatten(value, name + "."))
        else:
            rows[name] = value
    return rows


def print_metrics(metrics: dict, console: Console | None = None) -> None:
    """The short metrics table `rig run` prints: only the metrics that apply."""
    table = Table(title=f"{metrics.get('profile')} on {metrics.get('rig')}, seed "
                  f"{metrics.get('seed')}", show_header=True)
    table.add_column("metric")
    table.add_column("value", justify="right")
    for name, value in flatten(metrics).items():
        if value is not None and name not in ("profile", "rig", "seed"):
            table.add_row(name, fmt(value))
    (console or Console()).print(table)


def print_accept(record: dict, console: Console | None = None) -> None:
    """The acceptance table: one row per item, and the verdict in one sentence."""
    console = console or Console()
    table = Table(title=f"acceptance of unit {record['unit_id']}")
    table.add_column("item", no_wrap=True)
    for col in ("measured", "limit", "margin", "result"):
        table.add_column(col)
    for item in record["items"]:
        bound = {"max": "<=", "min": ">=", "eq": "="}[item["bound"]]
        table.add_row(item["item"], fmt(item["value"]), f"{bound} {fmt(item['limit'])}",
                      fmt(item["margin"]),
                      "[green]pass[/green]" if item["passed"] else "[red]FAIL[/red]")
    console.print(table)
    console.print(record["verdict"], soft_wrap=True)


def write_json(path: Path, data: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=2) + "\n")


def plot_run(directory: Path, name: str, run) -> list[Path]:
    """PNG plots like the thesis's figures: raw vs filtered acceleration, velocity and position
    against truth, roll/pitch against truth, a latency histogram."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    directory.mkdir(parents=True, exist_ok=True)
    t = run.t
    out = []

    def save(fig, suffix):
        path = directory / f"{name}-{suffix}.png"
        fig.tight_layout()
        fig.savefig(path, dpi=90)
        plt.close(fig)
        out.append(path)

    fig, ax = plt.subplots(figsize=(8, 3))
    ax.plot(t, run.acc[:, 0], lw=0.5, label="raw x")
    ax.plot(t, run.acc_f[:, 0], lw=0.8, label="filtered x")
    ax.set(xlabel="s", ylabel="counts", title="acceleration x")
    ax.legend()
    save(fig, "accel")

    fig, axs = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    axs[0].plot(t, run.vel[:, 0], label="estimate")
    axs[0].plot(t, run.truth_vel[:, 0], "--", label="truth")
    axs[0].set(ylabel="m/s", title="velocity x")
    axs[0].legend()
    axs[1].plot(t, run.pos[:, 0], label="estimate")
    axs[1].plot(t, run.truth_pos[:, 0], "--", label="truth")
    axs[1].set(xlabel="s", ylabel="m", title="position x")
    save(fig, "position")

    fig, ax = plt.subplots(figsize=(8, 3))
    ax.plot(t, np.degrees(run.roll), label="roll")
    ax.plot(t, np.degrees(run.pitch), label="pitch")
    ax.plot(t, np.degrees(run.truth_roll), "--", label="roll truth")
    ax.plot(t, np.degrees(run.truth_pitch), "--", label="pitch truth")
    ax.set(xlabel="s", ylabel="deg", title="attitude")
    ax.legend()
    save(fig, "attitude")

    fig, ax = plt.subplots(figsize=(6, 3))
    ax.hist(run.compute_cycles, bins=50)
    ax.set(xlabel="compute cycles per sample", ylabel="samples", title="latency")
    save(fig, "latency")
    return out


def write_run(directory: Path, result) -> None:
    """`--report DIR` of `rig run`: metrics JSON and plots."""
    name = result.metrics["profile"]
    write_json(directory / f"{name}-metrics.json", result.metrics)
    if result.run is not None:
        plot_run(directory, name, result.run)


def write_accept(directory: Path, record: dict) -> Path:
    """`--report DIR` of `rig accept`: one HTML page a line operator reads at a glance."""
    directory.mkdir(parents=True, exist_ok=True)
    write_json(directory / "accept.json", record)
    plots = []
    if record.get("run") is not None:
        plots = plot_run(directory, "accept", record["run"])
    rows = "".join(
        f"<tr class={'pass' if i['passed'] else 'fail'}><td>{html.escape(i['item'])}</td>"
        f"<td>{html.escape(fmt(i['value']))}</td><td>{i['bound']} {fmt(i['limit'])}</td>"
        f"<td>{fmt(i['margin'])}</td><td>{'PASS' if i['passed'] else 'FAIL'}</td></tr>"
        for i in record["items"])
    imgs = "".join(f'<img src="{p.name}">' for p in plots)
    verdict = "pass" if record["passed"] else "fail"
    unit = html.escape(str(record["unit_id"]))
    page = f"""<!doctype html><meta charset="utf-8"><title>unit {unit}</title>
<style>body{{font-family:sans-serif}} .pass{{background:#dfd}} .fail{{background:#fdd}}
h1.pass,h1.fail{{padding:.3em}} td,th{{padding:.2em .6em;text-align:left}}</style>
<h1 class={verdict}>Unit {unit}: {verdict.upper()}</h1>
<p>{html.escape(record['verdict'])}</p>
<table><tr><th>item</th><th>measured</th><th>limit</th><th>margin</th><th>result</th></tr>{rows}</table>
<p>firmware {record.get('fw_hash')} dialect {record.get('dialect_hash')}</p>{imgs}"""
    path = directory / "index.html"
    path.write_text(page)
    return path
