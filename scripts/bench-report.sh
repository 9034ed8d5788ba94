#!/usr/bin/env bash
# Re-run every criterion bench of dgnss and print the figures of BENCHMARKS.md.
#
# Usage (from the workspace root):
#   scripts/bench-report.sh                 # full run, ~6-8 min on an idle 2-core machine
#   scripts/bench-report.sh --quick         # criterion --quick: fewer samples, rougher figures
#   BENCHES="scenario ins" scripts/bench-report.sh   # a subset
#   REPORT_ONLY=1 scripts/bench-report.sh   # only print the table from target/criterion
# Extra arguments are passed to every bench binary (criterion options). The load average
# is printed before and after each bench: figures taken at a load above ~1 on 2 cores are
# pessimistic, and the 1-vs-2-thread ratio is only meaningful on an otherwise idle machine.
set -euo pipefail
cd "$(dirname "$0")/.."
BENCHES=${BENCHES:-"filter_update ins ins_epoch corrections imu world scenario"}
CRIT=${CARGO_TARGET_DIR:-target}/criterion

echo "== machine"
echo "date: $(date -u +%FT%TZ)   git: $(git rev-parse --short HEAD 2>/dev/null || echo '?')"
echo "cpu: $(lscpu | sed -n 's/^Model name: *//p' | head -1), nproc $(nproc), $(free -g | awk '/^Mem:/{print $2}') GiB RAM"
echo "rustc: $(rustc --version)"

if [ -z "${REPORT_ONLY:-}" ]; then
  echo "== building (cargo bench --no-run --features faer)"
  cargo bench --no-run --features faer 2>&1 | tail -1
  for b in $BENCHES; do
    echo "== $b: load before: $(cut -d' ' -f1-3 /proc/loadavg)"
    start=$(date +%s)
    cargo bench --features faer --bench "$b" -- "$@" 2>&1 | grep -E '^[A-Za-z_0-9]+/|time:|thrpt:|Warning' | grep -v '%' || true
    echo "== $b: load after: $(cut -d' ' -f1-3 /proc/loadavg), wall $(( $(date +%s) - start )) s"
  done
fi

echo "== figures (criterion point estimate: slope, or mean for flat sampling; derived ratios)"
python3 - "$CRIT" <<'PY'
import json, os, sys
root = sys.argv[1]
est = {}
for d, _, files in os.walk(root):
    if d.endswith(os.sep + "new") and "estimates.json" in files and "benchmark.json" in files:
        b = json.load(open(os.path.join(d, "benchmark.json")))
        e = json.load(open(os.path.join(d, "estimates.json")))
        # The figure criterion prints: the slope of linear sampling, else the mean (flat).
        pick = e.get("slope") or e["mean"]
        est[b["full_id"]] = (pick["point_estimate"] * 1e-9, b.get("throughput"))
def fmt(s):
    for unit, f in (("s", 1), ("ms", 1e3), ("µs", 1e6), ("ns", 1e9)):
        if s * f >= 1:
            return f"{s * f:.3g} {unit}"
    return f"{s * 1e9:.3g} ns"
print(f"{'bench':58} {'time':>10}")
for k in sorted(est):
    t, thr = est[k]
    extra = ""
    if thr and "Elements" in thr:
        extra = f"   {thr['Elements'] / t:,.1f} elem/s"
    print(f"{k:58} {fmt(t):>10}{extra}")
g = lambda k: est.get(k, (None,))[0]
print()
e2e = g("default_scenario/end_to_end_120s")
if e2e:
    print(f"one simulated second (sim + both filters): {fmt(e2e / 120)}; real-time factor (120 s): {120 / e2e:,.0f}x")
full = g("full_run/default_1800s")
if full:
    w = g("full_run/write_outputs_1800s") or 0.0
    print(f"full default run (1800 s, no files): {fmt(full)} = real-time factor {1800 / full:,.0f}x; + files {fmt(w)}")
for kind in ("replay", "independent"):
    t1, t2 = g(f"monte_carlo/{kind}/threads/1"), g(f"monte_carlo/{kind}/threads/2")
    if t1 and t2:
        print(f"monte carlo {kind}: 1 thread {4 / t1:.2f} runs/s, 2 threads {4 / t2:.2f} runs/s, scaling 2/1 = {t1 / t2:.2f}")
for grp, ns in (("pva_predict", range(14, 22)), ("pva_update", range(14, 22)),
                ("ins_predict", (20, 23, 25, 27)), ("ins_update", (20, 23, 25, 27))):
    for n in ns:
        d, fx, fa = (g(f"{grp}/{k}/{n}") for k in ("nalgebra_dyn", "nalgebra_fixed", "faer"))
        if d:
            r = [f"dyn {fmt(d)}"]
            if fx: r.append(f"fixed {fmt(fx)} (dyn/fixed {d / fx:.2f})")
            if fa: r.append(f"faer {fmt(fa)} (dyn/faer {d / fa:.2f})")
            print(f"{grp} n={n}: " + ", ".join(r))
d, fx, fa = (g(f"ins_accumulate_15/{k}") for k in ("nalgebra_dyn", "nalgebra_fixed", "faer"))
if d:
    print(f"ins_accumulate_15: dyn {fmt(d)}" + (f", fixed {fmt(fx)} (dyn/fixed {d / fx:.2f})" if fx else "")
          + (f", faer {fmt(fa)} (dyn/faer {d / fa:.2f}, fixed/faer {fx / fa:.2f})" if fa and fx else ""))
m, cov1, cov = g("ins/mechanization_step"), g("ins/covariance_per_second/block_1"), g("ins/covariance_per_second/block_20")
if m and cov:
    print(f"INS per simulated second at 200 Hz: mechanization {fmt(200 * m)}, covariance accumulation {fmt(cov)}"
          + (f" (per-sample discretization {fmt(cov1)}, ratio {cov1 / cov:.1f})" if cov1 else ""))
for m_sats in range(5, 13):
    e, cl = g(f"ins_epoch/one_second/{m_sats}"), g("ins_epoch/clone_baseline")
    if e:
        print(f"INS GNSS epoch (1 s of IMU + update, {m_sats} satellites): {fmt(e)}" + (f" ({fmt(e - cl)} without the clone)" if cl else ""))
PY
