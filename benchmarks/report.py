"""results.json -> markdown: one table per section, figures only from the results."""

from benchmarks import accuracy, core_avr, cycles, speed


def _f(v, digits=3):
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int) or (isinstance(v, float) and v.is_integer() and abs(v) >= 100):
        return f"{int(v):,}"
    if abs(v) >= 1000:
        return f"{v:,.0f}"
    return f"{v:.{digits}g}"


def _table(header: list[str], rows: list[list]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return out


def _cycles(r: dict) -> list[str]:
    out = []
    fw = r["firmware"]
    if fw:
        rows = [[st, _f(fw["stage_mean"][st]), _f(fw["stage_max"][st])]
                for st in cycles.FIRMWARE_STAGES]
        rows += [[label, _f(fw[k]), ""] for k, label in (
            ("compute_cycles_p50", "compute cycles p50"),
            ("compute_cycles_p99", "compute cycles p99"),
            ("compute_cycles_max", "compute cycles max"),
            ("cpu_duty", "cpu duty, a record per sample"),
            ("cpu_duty_in_service", "cpu duty in service (TLM_DIV 255; budget 0.5)"),
            ("overruns", "overruns"))]
        out += [f"The firmware (default pipeline) at {r['rate_hz']} Hz on `{r['profile']}`, "
                f"{fw['timing_windows']} RIG_TIMING windows (budget {r['budget_cycles']:,} "
                "cycles per sample):", "", *_table(["stage", "mean", "max"], rows), ""]
    else:
        out += ["The firmware is not built: no firmware figures.", ""]
    c = r["core"]
    rows = []
    for st in (*core_avr.STAGES, "compute"):
        d, s, q = c["default"][st], c["seed"][st], c["seed_over_default"][st]
        rows.append([st if st != "compute" else "compute (filter + fusion + integration)",
                     _f(d["mean"]), _f(d["p99"]), _f(s["mean"]), _f(s["p99"]),
                     f"{_f(q['mean'])}x / {_f(q['p99'])}x"])
    rows.append(["rate ceiling from compute p99, Hz", _f(c["default"]["rate_ceiling_hz"]), "",
                 _f(c["seed"]["rate_ceiling_hz"]), "", ""])
    out += [f"The estimation core alone on the emulated ATmega328P, default beside the seed "
            f"configuration, on {r['core_counts']}:", "",
            *_table(["stage", "default mean", "default p99", "seed mean", "seed p99",
                     "seed / default (mean / p99)"], rows)]
    if "firmware_minus_core_compute_p50" in r:
        out += ["", f"The firmware's compute p50 exceeds the core alone by "
                    f"{_f(r['firmware_minus_core_compute_p50'])} cycles per sample: interrupts "
                    "landing inside its stamped stages and its own build's inlining."]
    return out


def _speed(r: dict) -> list[str]:
    rows = [["idle test firmware", "-", "-", "-", "-", _f(r["idle"]["sim_s"]),
             _f(r["idle"]["wall_s"]),
             _f(r["idle"]["rtf"]), "-", _f(r["idle"]["child_cpu_s"] / r["idle"]["sim_s"]), "-",
             "-"]]
    for key in (k for k in r if k.startswith("full_")):
        x = r[key]
        rows.append([f"firmware, `{speed.PROFILE}`", x["rate_hz"], x.get("instrument", "uart"),
                     _f(x.get("cpu_duty")), _f(x["samples_received"]),
                     _f(x["sim_s"]), _f(x["wall_s"]), _f(x["rtf"]), _f(x.get("rtf_cpu_bound")),
                     _f(x["harness_cpu_s"] / x["sim_s"]), _f(x["host_cpu_s"] / x["sim_s"]),
                     _f(x["load_average_1min"])])
    out = [f"Simulated s per wall s (target >= {_f(r['target_rtf'])}x at 1 kHz: "
           f"{'met' if r.get('full_1000hz', {}).get('meets_target') else 'NOT met'}):", "",
           *_table(["run", "rate Hz", "instrument", "cpu duty", "samples observed", "sim s",
                    "wall s", "x real time", "x real time, CPU-bound",
                    "harness CPU s / sim s", "host CPU s / sim s", "load avg"], rows)]
    if "firmware" in r:
        out += ["", f"Full firmware: {r['firmware']}."]
    p = r.get("profile_1000hz")
    if p:
        out += ["", "Where the time goes at 1 kHz (CPU s per simulated s; host threads "
                "measured under cProfile):", "",
                *_table(["component", "CPU s / sim s"],
                        [[k, _f(v)] for k, v in sorted(p["cpu_s_per_sim_s"].items(),
                                                       key=lambda kv: -kv[1])]
                        + [[f"alone: {k.removesuffix('_s_per_sim_s').replace('_', ' ')}",
                            _f(v)] for k, v in p["alone_s_per_sim_s"].items()]),
                "", "Host functions by own CPU time (cProfile, all threads):", "",
                *_table(["function", "calls", "own s", "cumulative s"],
                        [[f"`{t['function']}`", _f(t["calls"]), _f(t["tottime_s"]),
                          _f(t["cumtime_s"])] for t in p["top_tottime"][:6]])]
    b = r.get("biggest_cost")
    if b:
        out += ["", f"Biggest cost at 1 kHz: **{b['what']}**, {_f(b['cpu_s_per_sim_s'])} CPU s "
                    f"per simulated s. All processes together use {_f(b['all_cpu_s_per_sim_s'])}"
                    f" CPU s per simulated s but the run takes {_f(b['wall_s_per_sim_s'])} wall "
                    "s: the rest is time no process of the run was on a CPU (hand-offs between "
                    "host and harness, or the 2 cores busy with other work: load average "
                    f"{_f(b['load_average_1min'])}). The harness runs "
                    f"{_f(b['simulated_mcycles_per_harness_cpu_s'])} M simulated cycles per CPU s;"
                    " with the idle firmware it costs "
                    f"{_f(b['harness_idle_cpu_s_per_sim_s'])} CPU s per simulated s, so nearly "
                    "all of its cost is simavr executing the firmware's instructions."]
    return out


def _throughput(r: dict) -> list[str]:
    rows = []
    for data in ("synthetic_rig_sample", "recorded_rail_tlog"):
        x = r.get(data)
        if not x:
            continue
        for parser in ("rig_parser", "pymavlink_parse_buffer"):
            p = x[parser]
            rows.append([data.replace("_", " "), parser.replace("_", " "), _f(p["frames"]),
                         _f(p["frames_per_s"]), _f(p["mb_per_s"])])
        rows.append([data.replace("_", " "), "rig / pymavlink", "", _f(x["ratio"]), ""])
    return [f"Host link parsing in {r['chunk_bytes']}-byte chunks, best of {r['repeats']}:", "",
            *_table(["bytes", "parser", "frames", "frames/s", "MB/s"], rows)]


def _accuracy(r: dict) -> list[str]:
    cols = r["columns"]
    header = ["filter"] + [c.replace("tilt_err_", "").replace("_deg", " °")
                           .replace("error_m", "error m").replace("hold_drift_m", "hold drift m")
                           for c in cols]
    rows = [[name] + [_f(r["table"][name][c]) for c in cols] for name in r["filters"]]
    leads = ["ours leads?"]
    for c in cols:
        if r["ours_leads"][c]:
            leads.append("yes")
        else:
            vals = {n: r["table"][n][c] for n in r["filters"] if r["table"][n][c] is not None}
            best = min(vals, key=vals.get) if vals else "n/a"
            leads.append(f"**no** (best: {best})")
    rows.append(leads)
    return [f"Tilt error (°) on `tilt` / `tilt-roll` and displacement on `{accuracy.RAIL}` at "
            f"{r['rate_hz']} Hz, {r['statistic']} {r['seeds']} ({r['samples_dropped']} samples "
            "dropped by the firmware in all these runs); n/a: does not apply:", "",
            *_table(header, rows)]


def _accuracy_section(r: dict) -> list[str]:
    return _accuracy(r) + ([""] + _against_limits(r) if "against_limits" in r else [])


def _against_limits(r: dict) -> list[str]:
    v = r["against_limits"]
    ours, thesis = v[accuracy.OURS], v[accuracy.THESIS]
    rows = [["calibration converged", "", f"{ours['converged']} of {len(r['seeds'])}", "",
             f"{thesis['converged']} of {len(r['seeds'])}", ""]]
    for item, e in ours["items"].items():
        t = thesis["items"].get(item)
        rows.append([item, _f(e["limit"]), _f(e["worst"]), f"{e['within']} of {e['of']}",
                     _f(t["worst"]) if t else "n/a", f"{t['within']} of {t['of']}" if t else ""])
    return [f"Ours beside the thesis's configuration against fixtures/limits.toml, per unit, "
            f"seeds {r['seeds'][0]}-{r['seeds'][-1]} at {r['rate_hz']} Hz: worst seed and seeds "
            "within. Calibration: each procedure on a fresh unit (CAL_MODE 0 ours, 1 the "
            "thesis's: 1000-sample means after 100 discarded, register steps until inside "
            "its deadzones); residuals re-measured after it. Rail and tilt: the thesis's float "
            "pipeline replayed on the counts our firmware read from the unit calibrated our "
            "way:", "",
            *_table(["figure", "limit", "ours, worst", "ours within", "thesis, worst",
                     "thesis within"], rows)]


def _scaling(r: dict) -> list[str]:
    rows = [[r[k]["workers"], _f(r[k]["wall_s"]), r[k]["summary"]] for k in ("n1", "n2")]
    return ["`pytest -m hil` wall time with pytest-xdist:", "",
            *_table(["workers", "wall s", "result"], rows),
            "", f"Speed-up with 2 workers: {_f(r['speedup_n2_over_n1'])}x."]


RENDER = {"cycles": ("Firmware cycles per stage", _cycles),
          "speed": ("Emulator speed", _speed),
          "throughput": ("Host link throughput", _throughput),
          "accuracy": ("Accuracy beside reference filters and the thesis", _accuracy_section),
          "scaling": ("Scaling of the HIL suite", _scaling)}


def render(results: dict, order: list[str]) -> str:
    m = results["machine"]
    out = [f"Measured {m['date_utc']} UTC on {m['nproc']} x {m['cpu']}, git {m['git']}, "
           f"firmware {m['firmware_hash'] or 'not built'}.", ""]
    hashes = {results["sections"][n].get("firmware_hash") for n in order}
    if len(hashes) > 1:
        out += [f"The firmware was rebuilt between sections (hashes {sorted(map(str, hashes))}): "
                "see each section's firmware_hash in results.json.", ""]
    for name in order:
        title, fn = RENDER[name]
        entry = results["sections"][name]
        out += [f"### {title}", ""]
        if "error" in entry:
            out += [f"Not measured: {entry['error']}"]
            continue
        try:
            out += fn(entry["result"])
        except KeyError as e:  # results of an older bench, kept from a partial run
            out += [f"Not shown: the stored result lacks {e} (rerun `python -m benchmarks {name}`)"]
        out.append("")
    return "\n".join(out)


README_BEGIN = ("<!-- benchmarks:begin (generated by `python -m benchmarks` from "
                "benchmarks/results.json) -->")
README_END = "<!-- benchmarks:end -->"


def _headline(sections: dict) -> list[list]:
    def result(name):
        return sections.get(name, {}).get("result")

    rows = []
    c = result("cycles")
    if c:
        fw, core = c["firmware"], c["core"]
        if fw:
            rows += [["firmware compute per sample at 1 kHz, p50 / p99 cycles",
                      f"{_f(fw['compute_cycles_p50'])} / {_f(fw['compute_cycles_p99'])}",
                      f"budget {_f(c['budget_cycles'])}"],
                     ["firmware CPU duty at 1 kHz in service (TLM_DIV 255) / with a "
                      "record per sample", f"{_f(fw['cpu_duty_in_service'])} / "
                      f"{_f(fw['cpu_duty'])}", "budget 0.5 in service"]]
        d, s = core["default"]["compute"], core["seed"]["compute"]
        rows.append(["core compute per sample on the AVR, p99 cycles", _f(d["p99"]),
                     f"thesis pipeline {_f(s['p99'])} "
                     f"({_f(core['seed_over_default']['compute']['p99'])}x)"])
    sp = result("speed")
    if sp:
        full = sp.get("full_1000hz")
        uart = sp.get("full_1000hz_uart")
        rows.append(["emulator, firmware at 1 kHz as in service, every sample observed by "
                     "probes, x real time (cpu duty)",
                     f"{_f(full['rtf'])} ({_f(full.get('cpu_duty'))}) at load "
                     f"{_f(full['load_average_1min'])}; CPU-bound {_f(full.get('rtf_cpu_bound'))}"
                     if full else "n/a",
                     f"target {_f(sp['target_rtf'])}x; a record per sample "
                     + (f"{_f(uart['rtf'])}x ({_f(uart['cpu_duty'])})" if uart else "n/a")
                     + f"; idle firmware {_f(sp['idle']['rtf'])}x"])
    t = result("throughput")
    if t:
        x = t["synthetic_rig_sample"]
        rows.append(["host link parsing, RIG_SAMPLE frames/s",
                     _f(x["rig_parser"]["frames_per_s"]),
                     f"pymavlink parse_buffer {_f(x['pymavlink_parse_buffer']['frames_per_s'])}"])
    sc = result("scaling")
    if sc:
        rows.append(["`pytest -m hil` wall s, 1 / 2 xdist workers",
                     f"{_f(sc['n1']['wall_s'])} / {_f(sc['n2']['wall_s'])}",
                     f"{_f(sc['speedup_n2_over_n1'])}x speed-up"])
    return rows


def readme(results: dict) -> str:
    """The README's Benchmarks section body: command, machine, headline figures, accuracy."""
    m, sections = results["machine"], results["sections"]
    out = [README_BEGIN, "```sh",
           "make benchmarks   # or: .venv/bin/python -m benchmarks [SECTION ...]",
           "```", "",
           f"Measured {m['date_utc']} UTC on {m['nproc']} x {m['cpu']} (git {m['git']}, "
           f"firmware {m['firmware_hash'] or 'not built'}); all sections and figures in "
           "[benchmarks/results.md](benchmarks/results.md), raw in `benchmarks/results.json`.", "",
           *_table(["measure", "ours", "beside"], _headline(sections)), ""]
    acc = sections.get("accuracy", {})
    if "result" in acc:  # the table against the limits stays in results.md: the README is short
        out += _accuracy(acc["result"]) + [""]
    failed = [n for n, e in sections.items() if "error" in e]
    if failed:
        out += [f"Not measured in this run: {', '.join(failed)} (see benchmarks/results.md).", ""]
    b = sections.get("speed", {}).get("result", {}).get("biggest_cost")
    if b:
        out += [f"Biggest remaining cost: the {b['what']} at 1 kHz, {_f(b['cpu_s_per_sim_s'])} "
                f"CPU s per simulated s of {_f(b['wall_s_per_sim_s'])} wall s, nearly all of it "
                f"simavr executing firmware instructions "
                f"({_f(b['simulated_mcycles_per_harness_cpu_s'])} M simulated cycles per CPU s; "
                "details in benchmarks/results.md).", ""]
    fw = (sections.get("cycles", {}).get("result") or {}).get("firmware")
    if fw:
        stages = {k: v for k, v in fw["stage_mean"].items() if k != "total"}
        top = max(stages, key=stages.get)
        out += [f"In the firmware at 1 kHz the largest stage is {top}, {_f(stages[top])} cycles "
                f"a sample on average; all stages together {_f(fw['stage_mean']['total'])} of "
                f"the {_f(sections['cycles']['result']['budget_cycles'])} available.", ""]
    out.append(README_END)
    return "\n".join(out) + "\n"


def update_readme(path, results: dict) -> None:
    """Replace the generated block of the README's Benchmarks section (nothing else)."""
    text = path.read_text()
    start, end = text.find(README_BEGIN), text.find(README_END)
    if start < 0 or end < 0:
        return
    path.write_text(text[:start] + readme(results).rstrip("\n") + text[end + len(README_END):])
