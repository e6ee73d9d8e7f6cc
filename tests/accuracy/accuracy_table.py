"""Merges `vkflow eval --json` and dis_eval.py --json files into one markdown table.

    /usr/bin/python3 tests/accuracy/accuracy_table.py [GROUP=]FILE.json ...

Rows are weights (their labels), columns the datasets, or GROUP when a file is given as
GROUP=FILE (a generated set read through the chairs layout, say). Cells: EPE in px; KITTI
also Fl-all in %.
"""

import json
import sys


def main(argv: list[str]) -> int:
    if not argv:
        print(__doc__, file=sys.stderr)
        return 2
    cells: dict[str, dict[str, str]] = {}
    columns: list[str] = []
    for arg in argv:
        group, _, path = arg.rpartition("=")
        with open(path) as f:
            results = json.load(f)["results"]
        for r in results:
            column = group or r["dataset"]
            if column not in columns:
                columns.append(column)
            text = f"{r['epe']:.3f}"
            if r["dataset"].startswith("kitti"):
                text += f" / {100 * r['fl_all']:.1f} %"
            cells.setdefault(r.get("weights_label") or r.get("weights"), {})[column] = text
    print("| model | " + " | ".join(columns) + " |")
    print("|---|" + "---:|" * len(columns))
    for label, row in cells.items():
        print(f"| {label} | " + " | ".join(row.get(c, "–") for c in columns) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
