"""Measure FRI reply times: the client against the emulator in real time, and fuzz the codec.

The emulator runs in a child process and sends a monitoring message every send
period; the client (this process) answers each with the SpeedExecutor moving
joint 4 out and back. Per send period it prints the cycles, the missed cycles
(a monitoring message not answered before the next was sent, in total and
while COMMANDING_ACTIVE), the reply time p50/p99/max as the emulator measured
it, its own send jitter, the share of each connection quality, and the load
average; it writes ``results.json`` (atomically) and one PNG per period under
--out. A period "holds" with 0 missed cycles while commanding and p99 < 300 µs.

With --fuzz N it first decodes N random and mutated datagrams with every
dialect (1e6 takes about a minute) and fails if any gives another error than
the codec's own. Exit status: 0; 1 when a fuzz input escaped; 2 for bad arguments.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import sys
from pathlib import Path

from hri_env.commands.arguments import display_path, non_negative_int

VERSIONS = ("1", "2.5", "2.7")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's options."""
    parser.add_argument(
        "--duration", type=float, default=30.0, metavar="S", help="seconds per period"
    )
    parser.add_argument(
        "--send-period-ms",
        type=int,
        nargs="+",
        choices=(1, 2, 5, 10),
        default=[1],
        help="send periods to measure, each in its own run (default: %(default)s)",
    )
    parser.add_argument("--version", choices=VERSIONS, default="2.7", help="FRI dialect")
    parser.add_argument("--cell", metavar="FILE", help="cell file (robot and home pose)")
    parser.add_argument("--cpu", type=non_negative_int, help="pin both processes to this CPU")
    parser.add_argument(
        "--realtime",
        action="store_true",
        help="run both processes under SCHED_FIFO (needs root or CAP_SYS_NICE)",
    )
    parser.add_argument(
        "--spin-us",
        type=float,
        default=0.0,
        help="the emulator busy-polls this long for each reply (keeps its own wake-up out)",
    )
    parser.add_argument(
        "--fuzz", type=non_negative_int, default=0, metavar="N", help="fuzz N datagrams first"
    )
    parser.add_argument("--seed", type=non_negative_int, default=0, help="fuzz seed")
    parser.add_argument("--out", type=Path, default=Path("results/fri-bench"), help="output folder")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--no-plot", action="store_true", help="write no PNG")


def run(args: argparse.Namespace) -> int:
    """Run the fuzz (if asked) and the latency runs; print and write the results."""
    if not (args.duration > 0.0 and args.duration <= 3600.0):
        print("error: --duration must be in (0, 3600] seconds", file=sys.stderr)
        return 2
    if not all(0.0 <= args.spin_us < 1000.0 * p for p in args.send_period_ms):
        print("error: --spin-us must be in [0, send period)", file=sys.stderr)
        return 2
    from tqdm import tqdm

    from hri_env.fileio import atomic_write
    from hri_env.hardware.fri.bench import result_dict, run_bench, save_plot
    from hri_env.hardware.fri.fuzz import fuzz_codecs

    output: dict = {"load_average_1_5_15": list(os.getloadavg()), "cpus": os.cpu_count()}
    if args.fuzz:
        with tqdm(total=args.fuzz, desc="fuzz", unit="dgram", disable=args.json) as bar:
            report = fuzz_codecs(args.fuzz, seed=args.seed, progress=lambda n: _advance(bar, n))
        output["fuzz"] = {
            "datagrams": report.datagrams,
            "decoded": report.decoded,
            "rejected": report.rejected,
            "escaped": [error for _, error in report.failures[:10]],
            "top_reasons": report.reasons.most_common(8),
        }
        if not args.json:
            print(
                f"fuzz: {report.datagrams} datagrams, {report.rejected} rejected with the "
                f"codec's error, {report.decoded} decoded, {len(report.failures)} escaped"
            )
    runs = []
    for period in args.send_period_ms:
        with tqdm(
            total=round(args.duration), desc=f"{period} ms", unit="s", disable=args.json
        ) as bar:
            result, raw = run_bench(
                period,
                args.duration,
                version=args.version,
                cell_path=args.cell,
                cpu=args.cpu,
                realtime=args.realtime,
                spin_s=args.spin_us * 1e-6,
                progress=functools.partial(_advance_seconds, bar),
            )
        entry = result_dict(result)
        if not args.no_plot:
            path = save_plot(result, raw, args.out / f"fri_bench_{period}ms.png")
            entry["plot"] = display_path(path)
        runs.append(entry)
        if not args.json:
            print(_line(result))
    output["runs"] = runs
    holding = [r["send_period_ms"] for r in runs if r["holds"]]
    output["fastest_holding_period_ms"] = min(holding) if holding else None
    atomic_write(args.out / "results.json", json.dumps(output, indent=2) + "\n")
    if args.json:
        print(json.dumps(output))
    else:
        load = ", ".join(f"{v:.2f}" for v in output["load_average_1_5_15"])
        print(f"load average {load} on {output['cpus']} CPUs; results: {display_path(args.out)}")
    escaped = bool(args.fuzz) and bool(output["fuzz"]["escaped"])
    return 1 if escaped else 0


def _advance(bar, done: int) -> None:
    """Move a tqdm bar to ``done``."""
    bar.update(done - bar.n)


def _advance_seconds(bar, elapsed_s: float) -> None:
    """Move a tqdm bar of seconds to the whole seconds elapsed (at most its total)."""
    _advance(bar, min(round(elapsed_s), bar.total))


def _line(result) -> str:
    quality = ", ".join(f"{k} {v:.1%}" for k, v in result.quality_fractions.items() if v > 0)
    verdict = "holds" if result.holds else "does not hold"
    return (
        f"{result.send_period_ms} ms: {result.cycles} cycles, missed {result.missed} "
        f"({result.missed_active} while commanding), reply p50 {result.reply_p50_us:.0f} µs "
        f"p99 {result.reply_p99_us:.0f} µs max {result.reply_max_us:.0f} µs, send jitter p99 "
        f"{result.send_late_p99_us:.0f} µs, quality {quality}, commanding "
        f"{result.active_fraction:.1%}{', SCHED_FIFO' if result.realtime else ''}"
        f"{f', spin {result.spin_us:.0f} µs' if result.spin_us else ''}; {verdict}"
        + (f"; client stops: {result.client_anomalies}" if result.client_anomalies else "")
    )
