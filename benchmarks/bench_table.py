"""Markdown table of a ``chil bench`` record file with ratios to paper-ChiL of the same run.

Run:  /work/venv/bin/python benchmarks/bench_table.py docs/data/bench/bench.json
"""

import json
import sys

if __name__ == "__main__":
    records = json.load(open(sys.argv[1]))["records"]
    ref = {(r["rows"], r["cols"]): r for r in records if r["method"] == "chil"}
    print(
        "| rings | method | bits | true bits | reached 9 bit | iterations to 9 bit | measurements (calib.) | "
        "meas. / ChiL | bench time s | time / ChiL | CPU s | delta T C |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in records:
        c = ref[(r["rows"], r["cols"])]
        it9 = "-" if r["iterations_to_9bit"] is None else f"{r['iterations_to_9bit']:g}"
        dt = "N/A" if r["delta_T_C"] is None else f"{r['delta_T_C']:g}"
        print(
            f"| {r['rows'] * r['cols']} | {r['method']} | {r['bits']:.2f} | {r['true_bits']:.2f} | "
            f"{r['reached_9bit']:.0%} | {it9} | {r['measurements']} ({r['calibration_measurements']}) | "
            f"{r['measurements'] / c['measurements']:.2f} | {r['bench_time_s']:.1f} | "
            f"{r['bench_time_s'] / c['bench_time_s']:.2f} | {r['cpu_time_s']:.2f} | {dt} |"
        )
