"""`python -m benchmarks [SECTION ...] | --render`: run the benchmark sections (all by default, in
order), write benchmarks/results.json and benchmarks/results.md, print the tables, and refresh the
generated block of the README's Benchmarks section.

A section that fails is recorded with its error and the rest still run. Naming sections runs
only those and keeps the other sections' last results in results.json; --render only renders
the stored results again.
"""

import json
import sys
import time
import traceback

from benchmarks import accuracy, common, cycles, report, scaling, speed, throughput

# Scaling last: it runs the HIL suite on both cores.
SECTIONS = {"cycles": cycles, "speed": speed, "throughput": throughput, "accuracy": accuracy,
            "scaling": scaling}
RESULTS = common.HERE / "results.json"
MARKDOWN = common.HERE / "results.md"


def render(results: dict) -> str:
    md = report.render(results, [n for n in SECTIONS if n in results["sections"]])
    MARKDOWN.write_text(md)
    report.update_readme(common.ROOT / "README.md", results)
    return md


def main(argv: list[str]) -> int:
    if argv == ["--render"]:
        print(render(json.loads(RESULTS.read_text())))
        return 0
    unknown = [a for a in argv if a not in SECTIONS]
    if unknown:
        print(f"unknown section(s) {', '.join(unknown)}; choose from {', '.join(SECTIONS)}",
              file=sys.stderr)
        return 2
    chosen = argv or list(SECTIONS)
    results = json.loads(RESULTS.read_text()) if argv and RESULTS.exists() else {}
    results["machine"] = common.machine()
    sections = results.setdefault("sections", {})
    failed = []
    for name in chosen:
        print(f"bench: {name} ...", file=sys.stderr, flush=True)
        start = time.perf_counter()
        try:
            entry = {"result": SECTIONS[name].run()}
        except Exception as e:  # reported in the results, so one section cannot sink the rest
            entry = {"error": f"{type(e).__name__}: {e}",
                     "traceback": traceback.format_exc(limit=4)}
            failed.append(name)
        now = common.machine()
        entry["ran_utc"], entry["firmware_hash"] = now["date_utc"], now["firmware_hash"]
        entry["duration_s"] = time.perf_counter() - start
        sections[name] = entry
        # written after every section, so a long run interrupted late keeps what it measured
        RESULTS.write_text(json.dumps(results, indent=1) + "\n")
        md = render(results)
    print(md)
    if failed:
        print(f"bench: failed sections: {', '.join(failed)} (see {RESULTS})", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
