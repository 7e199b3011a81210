"""Collect every benchmark of one tools/bench.sh run into the table of
medians and ratios (markdown on stdout, everything as JSON in RESULTS).

    python run_all.py RESULTS_DIR CRITERION_DIR

RESULTS_DIR holds the JSON lines the steps wrote (*.jsonl) and machine.txt;
CRITERION_DIR is target/criterion of the timing build.
"""
import glob
import json
import os
import sys


def criterion(crit, name):
    path = os.path.join(crit, *name.split("/"), "new", "estimates.json")
    try:
        return json.load(open(path))["median"]["point_estimate"]
    except (OSError, KeyError, ValueError):
        return None


def lines(results):
    out = {}
    for f in sorted(glob.glob(os.path.join(results, "*.jsonl"))):
        for ln in open(f):
            ln = ln.strip()
            if ln.startswith("{"):
                d = json.loads(ln)
                out[d.get("peer") or d.get("what")] = d
    return out


def fmt(v, unit="ns"):
    if v is None:
        return "n/a"
    if unit == "ns":
        return f"{v:,.0f} ns" if v >= 100 else f"{v:.1f} ns"
    return f"{v:,.0f}"


def main():
    results, crit = sys.argv[1], sys.argv[2]
    r = lines(results)
    get = lambda k, f="ns_per_sample": r.get(k, {}).get(f)  # noqa: E731
    core = criterion(crit, "step/stateless_core")
    step = criterion(crit, "step/estimator_step")
    dyn = criterion(crit, "dyn/dynamics_terms")
    cas, npb, pyl = get("casadi_c"), get("numpy_blocked"), get("python_loop")
    up1, up2 = get("uhp_py_core_1t"), get("uhp_py_core_2t")
    uf1, uf2 = get("uhp_py_fused_1t"), get("uhp_py_fused_2t")
    est_b = get("uhp_py_estimator_batch1000")
    est_loop = get("python_estimator_loop")
    cyc, lat, rep = r.get("cycle_path", {}), r.get("frame_to_subscriber", {}), r.get("replay", {})
    rss = r.get("daemon_rss", {})
    ratio = lambda a, b: f"{a / b:.2f}x" if a and b else "n/a"  # noqa: E731
    cpu = lambda k: r.get("cpu_" + k, {}).get("median_ns")  # noqa: E731
    rows = [
        ("Stateless core, Rust, thread CPU time (median of 31 passes)", fmt(cpu("stateless_core")), "<= 233 ns",
         f"CasADi C CPU time / Rust = {ratio(r.get('casadi_c', {}).get('cpu_median_ns'), cpu('stateless_core'))}"),
        ("`dynamics_terms`, thread CPU time", fmt(cpu("dynamics_terms")), "", ""),
        ("`Estimator` step, thread CPU time", fmt(cpu("estimator_step")), "<= 600 ns", ""),
        ("Stateless core, CasADi C, thread CPU time", fmt(r.get("casadi_c", {}).get("cpu_median_ns")), "", ""),
        ("Stateless core, Rust (`step/stateless_core`)", fmt(core), "<= 233 ns",
         f"CasADi C / Rust = {ratio(cas, core)}; numpy / Rust = {ratio(npb, core)}; Python / Rust = {ratio(pyl, core)}"),
        ("Stateless core, CasADi-generated C (gcc -O3 -march=native)", fmt(cas), "", ""),
        (f"Stateless core, numpy blocks of {r.get('numpy_blocked', {}).get('block', '?')}", fmt(npb), "", ""),
        ("Stateless core, numpy one call over 1e5 samples", fmt(get("numpy_one_call")), "", ""),
        ("Stateless core, plain Python per sample", fmt(pyl), "", ""),
        ("`dynamics_terms` (M, dM/dt, dT/dq, g, J's)", fmt(dyn), "", ""),
        ("One whole `Estimator` step", fmt(step), "<= 600 ns", ""),
        (f"Daemon per-cycle path, median / p99.9 ({fmt(cyc.get('n'), '')} cycles at 1 kHz)",
         f"{fmt(cyc.get('median_ns'))} / {fmt(cyc.get('p999_ns'))} (max {fmt(cyc.get('max_ns'))})",
         "<= 10 us / <= 50 us", ""),
        ("Frame to iceoryx2 subscriber (other process), median / p99 / p99.9 / max",
         " / ".join(fmt(lat.get(k)) for k in ("median_ns", "p99_ns", "p999_ns", "max_ns")), "p99 <= 50 us",
         f"{lat.get('received', '?')} of {lat.get('n', '?')} received"),
        (f"The same two without MCAP ({fmt(r.get('cycle_path_no_mcap', {}).get('n'), '')} cycles): per-cycle median / "
         "frame to subscriber median",
         f"{fmt(r.get('cycle_path_no_mcap', {}).get('median_ns'))} / "
         f"{fmt(r.get('frame_to_subscriber_no_mcap', {}).get('median_ns'))}", "", "what logging costs the loop"),
        ("Busy-polling subscriber, no notification (`outputs.notify = false`, "
         f"{fmt(r.get('cycle_path_poll', {}).get('n'), '')} cycles): per-cycle median / p99.9; "
         "frame to subscriber median / p99",
         f"{fmt(r.get('cycle_path_poll', {}).get('median_ns'))} / {fmt(r.get('cycle_path_poll', {}).get('p999_ns'))}; "
         f"{fmt(r.get('frame_to_subscriber_poll', {}).get('median_ns'))} / "
         f"{fmt(r.get('frame_to_subscriber_poll', {}).get('p99_ns'))}", "",
         "a controller spinning on its own core; without MCAP: "
         f"{fmt(r.get('cycle_path_no_mcap_poll', {}).get('median_ns'))} / "
         f"{fmt(r.get('frame_to_subscriber_no_mcap_poll', {}).get('median_ns'))}"),
        ("Replay with MCAP logging", f"{fmt(rep.get('frames_per_s'), '')} frames/s", ">= 200,000 frames/s",
         f"{rep.get('frames', '?')} frames"),
        ("uhp-py streaming estimator, batches of 1000",
         f"{fmt(est_b)} = {fmt(1e9 / est_b if est_b else None, '')} samples/s", ">= 1,000,000 samples/s",
         f"Python loop of the filter / uhp-py = {ratio(est_loop, est_b)} (>= 100x)"),
        ("Python per-sample estimator loop", fmt(est_loop), "", ""),
        ("uhp-py stateless core in batch, one call (`contact_force_estimate`), 1 thread / 2 threads",
         f"{fmt(uf1)} / {fmt(uf2)}", ">= 8x numpy",
         f"numpy / uhp-py = {ratio(npb, uf1)} (1 thread), {ratio(npb, uf2)} (2 threads); process CPU time "
         f"{fmt(get('uhp_py_fused_1t', 'process_cpu_ns'))} / {fmt(get('uhp_py_fused_2t', 'process_cpu_ns'))}"),
        ("uhp-py stateless core chained from 8 model functions, 1 / 2 Python threads", f"{fmt(up1)} / {fmt(up2)}",
         "", f"numpy / uhp-py = {ratio(npb, up1)} (1 thread), {ratio(npb, up2)} (2 threads)"),
        ("Daemon RSS (VmHWM, 10 s sim run)", f"{rss.get('vmhwm_kib', 0) / 1024:.1f} MiB" if rss else "n/a",
         "< 30 MiB", ""),
    ]
    ins = {k[len("instructions_"):]: v.get("per_call") for k, v in r.items() if k.startswith("instructions_")}
    if ins:
        rows.append(("callgrind instructions per call (portable x86-64 build, no AVX)",
                     ", ".join(f"{k} {v:,}" for k, v in ins.items()), "", "the stable figure on a shared machine"))
    print("| what | median | budget | ratios / notes |\n|---|---|---|---|")
    for w, m, b, n in rows:
        print(f"| {w} | {m} | {b} | {n} |")
    json.dump({"lines": r, "criterion": {"stateless_core": core, "estimator_step": step, "dynamics_terms": dyn}},
              open(os.path.join(results, "summary.json"), "w"), indent=1)


if __name__ == "__main__":
    main()
