#!/usr/bin/env python3
"""Read RINEX observation and navigation files with an independent reader (georinex,
https://github.com/geospace-code/georinex) and print what `tests/cli/world_output.rs` compares
with the project's own readers, as one JSON object on stdout.

Usage: rinex_independent_check.py OBS_OR_NAV_FILE...
Per observation file: epoch count, first and last epoch (ISO, GPS time scale as written),
the GPS satellites of the first epoch, and their first-epoch C1/C1C, L1/L1C, D1/D1C, S1/S1C.
Per navigation file: GPS satellites, and per satellite the IODE values and sqrt(A).
"""
import json
import math
import sys
import warnings

warnings.simplefilter("ignore")
import georinex  # noqa: E402


def obs_summary(path):
    o = georinex.load(path, use="G")
    names = {k[:2]: k for k in o.data_vars}
    first = o.isel(time=0)
    code = first[names["C1"]].dropna("sv")
    sats = [str(s) for s in code.sv.values]
    vals = {}
    for s in sats:
        row = {}
        for k in ("C1", "L1", "D1", "S1"):
            if k in names:
                v = float(first[names[k]].sel(sv=s).values)
                row[k] = None if math.isnan(v) else v
        vals[s] = row
    times = o.time.values
    return {
        "kind": "obs",
        "epochs": int(len(times)),
        "first": str(times[0])[:19],
        "last": str(times[-1])[:19],
        "sats": sats,
        "values": vals,
    }


def nav_summary(path):
    n = georinex.load(path)
    out = {}
    for s in n.sv.values:
        sv = n.sel(sv=s)
        iode = [int(v) for v in sv["IODE"].values if not math.isnan(v)]
        sqrta = [float(v) for v in sv["sqrtA"].values if not math.isnan(v)]
        out[str(s)] = {"iode": sorted(iode), "sqrtA": sqrta}
    return {"kind": "nav", "sats": out}


def main():
    res = {}
    for p in sys.argv[1:]:
        hdr = open(p, errors="replace").readline()
        is_nav = "NAV" in hdr[20:40].upper() or hdr[20:21] == "N"
        res[p] = nav_summary(p) if is_nav else obs_summary(p)
    json.dump(res, sys.stdout)


if __name__ == "__main__":
    main()
