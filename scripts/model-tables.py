#!/usr/bin/env python3
"""Markdown tables of a training run for docs/models/README.md: the held-out evaluation at each
stage (eval.jsonl) and the loss terms per block of iterations (metrics.jsonl; a resumed run
logs some iterations twice: the later row wins).

    python3 scripts/model-tables.py RUN_DIR [--block 250]
"""
import json
import sys
from collections import OrderedDict


def read_jsonl(path):
    rows = []
    try:
        with open(path) as f:
            for line in f:
                line = line.strip()
                if line:
                    rows.append(json.loads(line))
    except FileNotFoundError:
        pass
    return rows


def pct(v):
    return f"{100 * v:.1f}"


def eval_table(rows):
    out = [
        "| after iteration | visible O P / R / **F** | visible B F | amodal O P / R / **F** | amodal B F | occlusion cls P / R / **F** (acc) | eval s |",
        "|---|---|---|---|---|---|---|",
    ]
    by_iter = OrderedDict()
    for r in rows:
        by_iter[r["iteration"]] = r
    for it, r in sorted(by_iter.items()):
        v, a = r["visible"]["result"], r.get("amodal", {}).get("result", {})
        o = r.get("occlusion_classification", {})
        vo = f'{pct(v["Objects Precision"])} / {pct(v["Objects Recall"])} / **{pct(v["Objects F-measure"])}**'
        ao = f'{pct(a["Objects Precision"])} / {pct(a["Objects Recall"])} / **{pct(a["Objects F-measure"])}**' if a else "-"
        oc = f'{o["occ_cls_pre"]:.1f} / {o["occ_cls_rec"]:.1f} / **{o["occ_cls_f"]:.1f}** ({o["occ_cls_acc"]:.1f})' if o else "-"
        ab = pct(a["Boundary F-measure"]) if a else "-"
        out.append(f'| {it + 1} | {vo} | {pct(v["Boundary F-measure"])} | {ao} | {ab} | {oc} | {r.get("seconds", 0):.0f} |')
    return "\n".join(out)


def loss_table(rows, block):
    by_iter = OrderedDict()
    for r in rows:
        by_iter[r["iteration"]] = r
    names = []
    for r in by_iter.values():
        for n, _ in r["losses"]:
            if n not in names:
                names.append(n)
    out = ["| iterations | total | " + " | ".join(n.replace("loss_", "") for n in names) + " | s/it |",
           "|---|---|" + "---|" * len(names) + "---|"]
    blocks = OrderedDict()
    for it, r in sorted(by_iter.items()):
        blocks.setdefault(it // block, []).append(r)
    for b, rs in blocks.items():
        lo, hi = b * block, b * block + block - 1
        mean = lambda xs: sum(xs) / len(xs)
        cells = [f'{mean([r["total_loss"] for r in rs]):.3f}']
        for n in names:
            vals = [v for r in rs for k, v in r["losses"] if k == n]
            cells.append(f"{mean(vals):.3f}" if vals else "-")
        cells.append(f'{mean([r["time"] for r in rs]):.2f}')
        out.append(f"| {lo}-{hi} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def main():
    args = sys.argv[1:]
    if not args:
        print(__doc__)
        sys.exit(1)
    run = args[0]
    block = int(args[args.index("--block") + 1]) if "--block" in args else 250
    print(eval_table(read_jsonl(f"{run}/eval.jsonl")))
    print()
    print(loss_table(read_jsonl(f"{run}/metrics.jsonl"), block))


if __name__ == "__main__":
    main()
