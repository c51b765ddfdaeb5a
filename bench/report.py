#!/usr/bin/env python3
"""Writes bench/RESULTS.md from the JSON in target/bench-results/ (standard library only)."""

from __future__ import annotations

import argparse
import json
import math
import os
import re

REAL = [
    ("cascaded_tanks", "Cascaded Tanks", "V", ["test_w50", "test_w5"], "test_w50"),
    ("silverbox", "Silverbox", "mV", ["multisine", "arrow_full", "arrow_no_extrapolation"], "multisine"),
    ("wiener_hammerstein", "Wiener–Hammerstein", "mV", ["test"], "test"),
    ("emps", "EMPS", "mm", ["test"], "test"),
]
SCALE = {"V": 1.0, "mV": 1000.0, "mm": 1000.0}
SPEED_TARGET = 20.0


def load(path):
    try:
        with open(path) as f:
            txt = f.read().strip()
        return json.loads(txt.splitlines()[-1]) if not txt.startswith("{\n") else json.loads(txt)
    except (OSError, ValueError, IndexError):
        return None


def f(v, nd=4):
    if v is None:
        return "—"
    if isinstance(v, float) and not math.isfinite(v):
        return "diverged"
    if abs(v) >= 100:
        return f"{v:.1f}"
    return f"{v:.{nd}g}"


def secs(v):
    if v is None:
        return "—"
    if v < 0.1:
        return f"{v * 1000:.1f} ms"
    return f"{v:.3f} s" if v < 10 else f"{v:.1f} s"


def mib(kib):
    return "—" if kib is None else f"{kib / 1024:.0f} MiB"


def mm_time(res, name):
    try:
        with open(os.path.join(res, f"mmnarx_{name}.fit.time")) as fh:
            parts = fh.read().split()
        wall = float(parts[0])
        kib = None if parts[1] == "NA" else int(parts[1])
        return wall, kib
    except (OSError, IndexError, ValueError):
        return None, None


def grid_info(res, name):
    """mmnarx settings grid of one set (run.sh's mmnarx_<name>.grid.json) or None."""
    return load(os.path.join(res, f"mmnarx_{name}.grid.json"))


def stage_rmse(res, stage, test, unit):
    """(rmse in unit or None, diverged?) of the chosen model of one stage (run.sh's mmnarx_<stage>.*,
    e.g. multi_emps, oe_emps) on one test set; None if not run."""
    d = load(os.path.join(res, f"mmnarx_{stage}.{test}.sim.json"))
    if d is None:
        return None
    if d.get("diverged"):
        return (None, True)
    return (d["rmse"] * SCALE[unit], False) if d.get("rmse") is not None else None


def stage_cell(res, stage, test, unit):
    r = stage_rmse(res, stage, test, unit)
    if r is None:
        if not grid_info(res, stage):
            return "pending"
        return "fit failed" if stage.startswith("oe_") and not stage.startswith("oe_multi_") else "no setting fitted"
    return "diverged" if r[1] else f"{f(r[0])} {unit}"


def multi_rmse(res, name, test, unit):
    """(rmse in unit or None, diverged?) of the chosen multiple model on one test set; None if not run."""
    return stage_rmse(res, f"multi_{name}", test, unit)


def multi_cell(res, name, test, unit):
    return stage_cell(res, f"multi_{name}", test, unit)


def chosen_row(g):
    """The chosen setting of a grid (run.sh's grid.json) or None."""
    return next((r for r in (g or {}).get("settings", []) if r["index"] == g.get("chosen")), None)


def j_text(v, unit):
    return f"{f(v * SCALE[unit])} {unit}" if v is not None else "—"


def oe_base(res, name):
    """The options every output-error fit of a set starts with: the single-model winner's (run.sh)."""
    ch = chosen_row(grid_info(res, name))
    return (ch["options"] + " --output-error") if ch else ""


def oe_setting(res, name, options):
    """An output-error multiple-model setting without the winner's options: schedule, zones, buffer, μ."""
    base = oe_base(res, name)
    return options[len(base):].strip() if base and options.startswith(base) else options


def modes_text(modes, unit):
    return "; ".join(f"{m.get('range')}: n={m.get('n')}, p={m.get('p')}, nk={m.get('nk')}, l={m.get('l')}"
                     for m in modes or [])


def common_prefix(g):
    """The base options every setting of a grid starts with (shown once above the table)."""
    opts = [r["options"] for r in g.get("settings", [])] + [r["options"] for r in g.get("failed", [])]
    if not opts:
        return ""
    pre = os.path.commonprefix(opts)
    return pre[: pre.rfind(" --") + 1].strip() if " --" in pre else ""


def target_of(an):
    """The published polynomial NARX figure of a set's anchors, or None."""
    return (an.get("polynomial_narx") or {}).get("rmse")


def machine_file(path):
    m = {}
    try:
        for line in open(path):
            k, _, v = line.partition(":")
            m[k.strip()] = v.strip()
    except OSError:
        pass
    return m


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--results", default="target/bench-results")
    p.add_argument("--out", default="bench/RESULTS.md")
    p.add_argument("--anchors", default="bench/anchors.json")
    a = p.parse_args()
    res = a.results
    anchors = load(a.anchors) or {}
    machine = machine_file(os.path.join(res, "machine.txt"))
    mpeer = machine_file(os.path.join(res, "machine_peer.txt"))
    mm_avail = (open(os.path.join(res, "mmnarx_available.txt")).read().strip() == "1"
                if os.path.exists(os.path.join(res, "mmnarx_available.txt")) else False)

    L = []
    w = L.append
    w("# Benchmark results: mmnarx vs SysIdentPy (FROLS polynomial NARX)\n")
    w(f"Generated by `bench/report.py` from `{res}/` — date {machine.get('date', '?')}, "
      f"commit {machine.get('git', '?')}, {'quick' if machine.get('quick') == '1' else 'full'} run.\n")
    w(f"Machine: {machine.get('nproc', '?')} cores ({machine.get('cpu', '?')}), {machine.get('mem', '?')} RAM, "
      f"Linux {machine.get('kernel', '?')}; shared with other jobs while measured, so times are indicative "
      f"(peer runs under `nice -n 10`, one at a time).\n")
    if mpeer and mpeer.get("git") != machine.get("git"):
        w(f"SysIdentPy results: measured on {mpeer.get('date', '?')} (commit {mpeer.get('git', '?')}, same "
          f"machine class: {mpeer.get('nproc', '?')} cores, {mpeer.get('cpu', '?')}) and reused by "
          f"`bench/run.sh --mmnarx-only`; the peer code and data files are unchanged since. The two tools' "
          f"times were therefore taken under different background load on the shared machine: treat speed-ups "
          f"as indicative to a factor of a few (a `bench/run.sh --quick` rerun of the peer measured it 2–5× "
          f"faster than the stored figures on Cascaded Tanks, EMPS and N ≤ 1e5); RMSEs are unaffected.\n")
    if not mm_avail:
        w("> **mmnarx column: pending.** The `mmnarx` binary on this commit has no `fit`/`simulate` "
          "command yet, so `bench/run.sh` skipped it; every mmnarx cell below reads \"pending\". The "
          "SysIdentPy numbers are measured.\n")
    have_multi = any(grid_info(res, f"multi_{n}") for n, *_ in REAL)
    if have_multi:
        w("> **Multiple-model mmnarx** (`mmnarx fit --schedule y --zones ... --local ...`, scheduled on the output y): "
          "one grid per real set (table in `bench/run.sh`, `MULTI_*`), the setting chosen by validation only — "
          "the rolling-origin `J_cv` (`--cv 3`) on the short Cascaded Tanks record (the grid and rule of "
          "`tests/cascaded_tanks.rs`), the fit's mixed free-run validation `J` on the last 30 % of the long records "
          "(EMPS, Silverbox, Wiener–Hammerstein). Where it misses is stated under \"Targets missed\".\n")
    if have_multi and any(grid_info(res, f"oe_{n}") for n, *_ in REAL):
        w("> **Output-error mmnarx** (`mmnarx fit ... --output-error`): the winning single-model setting refitted "
          "with its parameters refined on the free-run error, alone and as a multiple model shrunk toward it; "
          "table and choice rule under \"Output-error stage\".\n")
    if not have_multi:
        w("> **Multiple-model mmnarx: pending.** No multiple-model results in this results directory "
          "(the binary has no `--schedule`, or the stage was not run); the multiple-model column reads \"pending\".\n")

    # ------------------------------------------------------------------ main table
    w("## Main table\n")
    w("Main test set per data set, free-run RMSE in the set's unit; fit time = SysIdentPy settings search + "
      "final fit vs mmnarx's whole settings grid (every `mmnarx fit` of the grid, wall time, each one search + refit); "
      "in brackets the single `mmnarx fit` of the chosen setting.\n")
    w("The multiple-model columns: free-run test RMSE of the multiple model chosen by validation (`diverged` = its "
      "free run on the test set left the finite range), and the wall time of its whole grid (in brackets the chosen fit).\n")
    w("| data set | test | SysIdentPy RMSE | mmnarx single-model RMSE | mmnarx / SysIdentPy | mmnarx multiple-model | "
      "polynomial NARX (published) | SysIdentPy fit | mmnarx fit: grid (chosen) | speed-up | multiple-model fit: grid (chosen) |")
    w("| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for name, title, unit, tests, main_test in REAL:
        peer = load(os.path.join(res, f"sysidentpy_{name}.json"))
        ms = load(os.path.join(res, f"mmnarx_{name}.{main_test}.sim.json"))
        g = grid_info(res, name)
        wall, _ = mm_time(res, name)
        if peer is None and ms is None:
            continue
        pr = peer["final"]["tests"][main_test]["rmse_unit"] if peer and main_test in peer["final"]["tests"] else None
        mr = ms["rmse"] * SCALE[unit] if ms and ms.get("rmse") is not None else None
        ptot = (peer["search_seconds"] + peer["fit_seconds_final"]) if peer else None
        gt = g.get("grid_wall_seconds") if g else None
        sp = (ptot / gt) if (ptot and gt) else None
        an = (anchors.get(name, {}).get("polynomial_narx") or {}).get("rmse")
        mg = grid_info(res, f"multi_{name}")
        mmc = multi_cell(res, name, main_test, unit)
        mwall, _ = mm_time(res, f"multi_{name}")
        mgt = (f"{secs(mg['grid_wall_seconds'])} ({secs(mwall)})" if mg and mg.get("chosen") is not None
               else ("no setting fitted" if mg else "pending"))
        w(f"| {title} | {main_test} | {f(pr)} {unit} | {f(mr) + ' ' + unit if mr is not None else 'pending'} | "
          f"{f(mr / pr, 3) if (mr is not None and pr) else '—'} | {mmc} | {f(an) + ' ' + unit if an is not None else '—'} | "
          f"{secs(ptot)} | {secs(gt) if gt is not None else 'pending'} ({secs(wall)}) | "
          f"{(f(sp, 3) + '×') if sp else '—'} | {mgt} |")
    w("")
    # ------------------------------------------------------------------ output-error stage
    have_oe = any(grid_info(res, f"oe_{n}") or grid_info(res, f"oe_multi_{n}") for n, *_ in REAL)
    if have_oe:
        w("## Output-error stage\n")
        w("The winning single-model setting above refitted with `--output-error` (its parameters refined by "
          "Levenberg–Marquardt on the free-run error, from the least-squares estimate), alone and as a multiple "
          "model (`--schedule y --zones Z --buffer B --shrink μ`: every mode starts as the refined global model and "
          "is shrunk toward it by μ), the multiple model's setting chosen by the smallest validation `J` of the fit "
          "(free run on the last 30 % of the training record; grids in `bench/run.sh`, `OE_*`). Main test set, "
          "free-run RMSE; the least-squares columns repeat the main table. Validation J of the chosen fits, "
          "least-squares single / output-error single / output-error multiple (each the free run of the model "
          "fitted on the first 70 %, before the whole-record refit). Fit time: wall time of the one output-error "
          "single fit; of the whole output-error multiple grid (in brackets its chosen fit). The bench does not "
          "choose between least squares and output error (both are reported): the refined model's validation J "
          "can exceed the least-squares J of the same structure while its test RMSE is lower, so validation "
          "alone would not have picked output error there.\n")
        w("| data set | test | mmnarx single (LS) | mmnarx multiple (LS) | single, output error | "
          "multiple, output error | chosen multiple setting | polynomial NARX (published) | "
          "validation J: LS / OE single / OE multiple | output-error single fit | output-error multiple fit: grid (chosen) |")
        w("| --- | --- | ---: | ---: | ---: | ---: | --- | ---: | ---: | ---: | ---: |")
        for name, title, unit, tests, main_test in REAL:
            og, omg = grid_info(res, f"oe_{name}"), grid_info(res, f"oe_multi_{name}")
            if og is None and omg is None:
                continue
            ms = load(os.path.join(res, f"mmnarx_{name}.{main_test}.sim.json"))
            mr = ms["rmse"] * SCALE[unit] if ms and ms.get("rmse") is not None else None
            an = (anchors.get(name, {}).get("polynomial_narx") or {}).get("rmse")
            mmfit = load(os.path.join(res, f"mmnarx_{name}.fit.json")) or {}
            och, omch = chosen_row(og), chosen_row(omg)
            owall, _ = mm_time(res, f"oe_{name}")
            omwall, _ = mm_time(res, f"oe_multi_{name}")
            setting = oe_setting(res, name, omch["options"]) if omch else "—"
            js = " / ".join(j_text(v, unit) for v in (mmfit.get("J"), (och or {}).get("J"), (omch or {}).get("J")))
            w(f"| {title} | {main_test} | {f(mr) + ' ' + unit if mr is not None else 'pending'} | "
              f"{multi_cell(res, name, main_test, unit)} | {stage_cell(res, f'oe_{name}', main_test, unit)} | "
              f"{stage_cell(res, f'oe_multi_{name}', main_test, unit) if omg or og is None else 'not run'} | "
              f"{'`' + setting + '`' if omg else '—'} | "
              f"{f(an) + ' ' + unit if an is not None else '—'} | {js} | "
              f"{secs(owall) if och else ('failed' if og else 'pending')} | "
              f"{(secs(omg['grid_wall_seconds']) + ' (' + secs(omwall) + ')') if omch else ('no setting fitted' if omg else 'not run')} |")
        w("")

    w("## Protocol (identical for both tools)\n")
    w("* Same training file, same test files (`bench/data/`, gzipped copies of the official splits).")
    w("* Settings chosen on the last 30 % of the training record only (free-run RMSE on that tail); "
      "the winner is refitted on the whole training record. No test-set choices.")
    w("* Free-run simulation from the test input only; the first max(W, largest lag) test rows take the "
      "measured output as initial condition and are not scored (W = official initialisation window). "
      "SysIdentPy: `predict(X, y, steps_ahead=None)` uses `y[:max_lag]` as initial condition, so it is "
      "given the test rows from max(W, lag) − lag on; its simulation is checked against an independent "
      "re-simulation from the fitted term list (max difference shown in the JSON, ~1e-14).")
    w("* mmnarx (single model): per data set a small grid of settings (table in `bench/run.sh`: intercept off/on × "
      "linear or `--inputs y` with smax 2, 3, 4, over a base range of n, p, nk, κ weights 1,1,0); each `mmnarx fit` "
      "picks n, p, nk inside its range on the validation tail and refits; across the grid the smallest validation J "
      "(printed by the fit) wins. Only the winner is simulated on the test sets.")
    w("* mmnarx (multiple model): `mmnarx fit ... --schedule y --zones Z|auto:K [--buffer DZ] --local hard|weighted`, "
      "scheduled on the output y. Cascaded Tanks: the grid of `tests/cascaded_tanks.rs` "
      "(`multiple_model_chosen_by_rolling_origin_validation`: nk = 1, intercept, {linear, y in the dictionary with smax 2, 3} × "
      "zones {auto:2, auto:3, 4|6, 3.5|5|6.5, 9 = overflow y ≥ 9 V} × buffer {default, 1.0} × {hard, weighted} × "
      "per-mode criterion {simulation, prediction}, 120 fits), chosen by the smallest rolling-origin `J_cv` of `--cv 3` "
      "(3 held-out windows after the first half of the training record, each simulated by a model fitted on the rows "
      "before it: a steadier score than the single 30 % tail on a 1024-row record). EMPS, Silverbox, Wiener–Hammerstein: "
      "the single-model dictionary grid × zones {auto:2, auto:3}, weighted, default buffers (16 fits), chosen by the "
      "smallest mixed free-run validation `J` on the last 30 %. Settings the fit refuses (a mode with too few samples "
      "or no stable candidate) drop out. Only the winner is simulated on the test sets.")
    if have_oe:
        w("* mmnarx (output error, `mmnarx fit ... --output-error`): no new structure choice. Single model: the chosen "
          "single-model command line plus `--output-error` (its parameters refined by Levenberg–Marquardt on the free-run "
          "error, from the least-squares estimate, on the first 70 % for the validation J, then on the whole record). "
          "Multiple model: the same plus `--schedule y --zones Z [--buffer B] --shrink μ` (every mode a copy of the refined "
          "global model, shrunk toward it by μ): Cascaded Tanks the grid of `tests/cascaded_tanks.rs` "
          "(`output_error_grid`: zones {6, 8, 9, 5|8, 4|6|8} × buffer {0.5, 1} × "
          "μ {0.001, 0.01, 0.1}, 30 fits); EMPS and Silverbox zones {auto:2, auto:3} × μ {0.001, 0.01, 0.1}, default "
          "buffer; Wiener–Hammerstein auto:2 × the same μ (its fits take ~45 s each, `OE_MODES`); chosen by the smallest validation `J` of the fit "
          "(free run, last 30 %), ties: the earlier setting. Only the winner is simulated on the test sets.")
    w("* SysIdentPy grid: ylag × xlag × degree (2, 3) × n_terms; FROLS with `LeastSquares`, one FROLS run "
      "per (ylag, xlag, degree) with the largest n_terms, every smaller n_terms evaluated as its prefix "
      "(FROLS is greedy, so that is the model FROLS returns for that n_terms).")
    w("* Fit time: wall clock. SysIdentPy: 'final fit' = the one FROLS fit on the whole record with the "
      "chosen settings; 'search' = the whole settings search (process wall time). mmnarx: wall time of "
      "each whole `mmnarx fit` process (CSV read, structure search, refit, model write; nanosecond clock around it), "
      "summed over the set's settings grid for the comparison, peak RSS from GNU time `%M`. Peak memory: ru_maxrss / GNU time "
      "%M of the process (includes interpreter, libraries and the data).\n")

    # ------------------------------------------------------------------ real data sets
    w("## Real data sets: free-run test RMSE\n")
    misses = []
    for name, title, unit, tests, main_test in REAL:
        peer = load(os.path.join(res, f"sysidentpy_{name}.json"))
        mmfit = load(os.path.join(res, f"mmnarx_{name}.fit.json"))
        an = anchors.get(name, {})
        w(f"### {title} [{unit}]\n")
        if peer is None and mmfit is None:
            w("Not run (quick mode or failure).\n")
            continue
        w("| test set | W | scored samples | SysIdentPy RMSE | mmnarx RMSE | mmnarx / SysIdentPy | mmnarx multiple-model RMSE |")
        w("| --- | ---: | ---: | ---: | ---: | ---: | ---: |")
        peer_main = None
        mm_main = None
        for t in tests:
            pt = (peer or {}).get("final", {}).get("tests", {}).get(t)
            ms = load(os.path.join(res, f"mmnarx_{name}.{t}.sim.json"))
            pr = pt["rmse_unit"] if pt else None
            mr = ms.get("rmse") * SCALE[unit] if ms and ms.get("rmse") is not None else None
            ratio = (mr / pr) if (pr and mr is not None and math.isfinite(pr)) else None
            if t == main_test:
                peer_main, mm_main = pr, mr
            samples = pt["samples"] if pt else (ms.get("samples") if ms else None)
            W = pt["init_window"] if pt else "—"
            w(f"| {t} | {W} | {samples if samples is not None else '—'} | {f(pr)} | "
              f"{f(mr) if mr is not None else 'pending'} | {f(ratio, 3) if ratio else '—'} | "
              f"{multi_cell(res, name, t, unit).removesuffix(' ' + unit)} |")
        w("")
        if peer:
            c = peer["chosen"]
            w(f"SysIdentPy {peer.get('tool_version')}: chosen ylag={c['ylag']}, xlag={c['xlag']}, degree={c['degree']}, "
              f"n_terms={c['n_terms']} (validation RMSE {f(peer['validation_rmse'] * SCALE[unit])} {unit}, "
              f"{len(peer['search']['candidates'])} candidates); final fit {secs(peer['fit_seconds_final'])}, "
              f"search {secs(peer['search_seconds'])}; peak memory final {mib(peer['peak_rss_kib_final'])}, "
              f"search {mib(peer['peak_rss_kib_search'])}.\n")
        wall, kib = mm_time(res, name)
        g = grid_info(res, name)
        if mmfit:
            J = mmfit.get("J")
            w(f"mmnarx (single model): chosen n={mmfit.get('n')}, p={mmfit.get('p')}, nk={mmfit.get('nk')}, l={mmfit.get('l')}, "
              f"{len(mmfit.get('terms') or [])} terms (validation J {f(J * SCALE[unit]) if J is not None else '—'} {unit}, "
              f"{mmfit.get('candidates')} candidates); chosen fit wall {secs(wall)}, peak memory {mib(kib)}"
              + (f"; whole grid {secs(g['grid_wall_seconds'])}, peak {mib(g['grid_peak_rss_kib'])}" if g else "") + ".\n")
            if g:
                w("mmnarx settings grid (choice: smallest validation J; the test set is read only for the chosen row):\n")
                w("| # | options | validation J | n | p | nk | l | terms | candidates | fit wall | peak |")
                w("| ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
                fitted = {r["index"] for r in g["settings"]}
                for r in g["settings"]:
                    mark = " **chosen**" if r["index"] == g.get("chosen") else ""
                    Jr = r.get("J")
                    w(f"| {r['index']}{mark} | `{r['options']}` | {f(Jr * SCALE[unit]) + ' ' + unit if Jr is not None else 'unstable'} | "
                      f"{r['n']} | {r['p']} | {r['nk']} | {r['l']} | {r['terms']} | {r['candidates']} | "
                      f"{secs(r['wall_seconds'])} | {mib(r['peak_rss_kib'])} |")
                for fr in g.get("failed", []):
                    w(f"| {fr['index']} | `{fr['options']}` | failed: {fr['reason']} | | | | | | | | |")
                w("")
        else:
            w("mmnarx: pending.\n")
        mg = grid_info(res, f"multi_{name}")
        mm_multi = None
        if mg:
            key = mg.get("score_key", "J")
            ch = next((r for r in mg["settings"] if r["index"] == mg.get("chosen")), None)
            mwall, mkib = mm_time(res, f"multi_{name}")
            w(f"mmnarx multiple-model: {len(mg['settings'])} of {len(mg['settings']) + len(mg.get('failed', []))} "
              f"settings fitted (the others refused: a mode without a stable candidate or with too few samples); "
              f"choice: {mg['rule']}.")
            if ch:
                mr_main = multi_rmse(res, name, main_test, unit)
                mm_multi = mr_main
                w(f"Chosen: `{ch['options']}` — zones {ch.get('zones')}, buffers {ch.get('buffers')}; modes: "
                  f"{modes_text(ch.get('modes'), unit)}; validation J {f(ch['J'] * SCALE[unit]) if ch.get('J') is not None else '—'} {unit}"
                  + (f", rolling-origin J_cv {f(ch['cv_J'] * SCALE[unit])} {unit}" if ch.get("cv_J") is not None else "")
                  + f"; chosen fit wall {secs(mwall)}, peak {mib(mkib)}; whole grid {secs(mg['grid_wall_seconds'])}, "
                  f"peak {mib(mg['grid_peak_rss_kib'])}.")
                for t in tests:
                    d = load(os.path.join(res, f"mmnarx_multi_{name}.{t}.sim.json"))
                    if d and d.get("diverged"):
                        w(f"On {t} the chosen multiple model diverged: `{d.get('reason')}`.")
                        try:
                            warn = [ln.strip() for ln in open(os.path.join(res, f"mmnarx_multi_{name}.{t}.sim.stderr"))
                                    if ln.startswith("warning:")]
                        except OSError:
                            warn = []
                        for ln in warn:
                            w(f"  `{ln}`")
                if name == "cascaded_tanks":
                    w("(`tests/cascaded_tanks.rs` pins this choice at J_cv 0.5084 V and test RMSE 0.5905 V through the "
                      "library; the CLI `simulate` path measures it as above. That test's own single-model grid, nk = 1, "
                      "reaches 0.5771 V; the bench's single-model grid, nk 0..1, reaches the lower figure in the table.)")
            w("")
            rows = sorted(mg["settings"], key=lambda r: (r["score"] if r.get("score") is not None else math.inf, r["index"]))
            top = rows[:12]
            w(f"Multiple-model settings grid ({'best 12 of ' + str(len(rows)) + ' fitted, ' if len(rows) > 12 else ''}"
              f"sorted by the selection score `{key}`; the test set is read only for the chosen row):\n")
            w(f"| # | options (after `{common_prefix(mg)}`) | selection score {key} | validation J | modes (n, p, nk, l) | fit wall |")
            w("| ---: | --- | ---: | ---: | --- | ---: |")
            pre = common_prefix(mg)
            for r in top:
                mark = " **chosen**" if r["index"] == mg.get("chosen") else ""
                sc = r.get("score")
                w(f"| {r['index']}{mark} | `{r['options'][len(pre):].strip() or '-'}` | "
                  f"{f(sc * SCALE[unit]) + ' ' + unit if sc is not None else 'unstable'} | "
                  f"{f(r['J'] * SCALE[unit]) + ' ' + unit if r.get('J') is not None else 'unstable'} | "
                  f"{' / '.join(f'({m.get(chr(110))}, {m.get(chr(112))}, {m.get(chr(110) + chr(107))}, {m.get(chr(108))})' for m in r.get('modes') or [])} | "
                  f"{secs(r['wall_seconds'])} |")
            w("")
        og, omg = grid_info(res, f"oe_{name}"), grid_info(res, f"oe_multi_{name}")
        oe_misses = []
        if og or omg:
            w("Output-error stage (the chosen single-model setting above refitted with `--output-error`; "
              "table `OE_*` in `bench/run.sh`):\n")
            w("| test set | single (LS) | single, output error | multiple (LS) | multiple, output error |")
            w("| --- | ---: | ---: | ---: | ---: |")
            for t in tests:
                ms = load(os.path.join(res, f"mmnarx_{name}.{t}.sim.json"))
                mr = ms.get("rmse") * SCALE[unit] if ms and ms.get("rmse") is not None else None
                w(f"| {t} | {f(mr) if mr is not None else 'pending'} | "
                  + " | ".join(stage_cell(res, st, t, unit).removesuffix(' ' + unit) if grid_info(res, st) else "not run"
                               for st in (f"oe_{name}", f"multi_{name}", f"oe_multi_{name}")) + " |")
            w("")
            base = oe_base(res, name)
            w(f"All output-error fits: `{base}`" + (" + the setting shown." if omg else "."))
            och = chosen_row(og)
            owall, okib = mm_time(res, f"oe_{name}")
            if och:
                w(f"Single model, output error: one fit (no choice); n={och['modes'][0].get('n')}, "
                  f"p={och['modes'][0].get('p')}, nk={och['modes'][0].get('nk')}, l={och['modes'][0].get('l')} "
                  f"(the structure of the least-squares search); validation J {j_text(och.get('J'), unit)} "
                  f"(least squares, same structure: {j_text((mmfit or {}).get('J'), unit)}); fit wall {secs(owall)}, "
                  f"peak {mib(okib)}.")
            elif og:
                why = "; ".join(fr["reason"] for fr in og.get("failed", [])) or "no finite validation J"
                w(f"Single model, output error: the fit failed: `{why}`.")
            omch = chosen_row(omg)
            if og and not omg:
                w("Multiple model, output error: not run (empty `OE_MODES` entry in `bench/run.sh`: one fit of it "
                  "takes about 1.5× the single fit above, timed once, so even one setting would take the stage "
                  "beyond its ~5 min budget).")
            if omg:
                nf = len(omg.get("failed", []))
                w(f"Multiple model, output error: {len(omg['settings'])} of {len(omg['settings']) + nf} settings fitted; "
                  f"choice: {omg['rule']}.")
            if omch:
                omwall, omkib = mm_time(res, f"oe_multi_{name}")
                w(f"Chosen: `{oe_setting(res, name, omch['options'])}` — zones {omch.get('zones')}, buffers "
                  f"{omch.get('buffers')}; validation J {j_text(omch.get('J'), unit)}; chosen fit wall {secs(omwall)}, "
                  f"peak {mib(omkib)}; whole grid {secs(omg['grid_wall_seconds'])}, peak {mib(omg['grid_peak_rss_kib'])}.")
            for st in (f"oe_{name}", f"oe_multi_{name}"):
                for t in tests:
                    d = load(os.path.join(res, f"mmnarx_{st}.{t}.sim.json"))
                    if d and d.get("diverged"):
                        w(f"On {t} the chosen {'multiple' if 'multi' in st else 'single'} output-error model "
                          f"diverged: `{d.get('reason')}`.")
            if name == "cascaded_tanks" and omg:
                w("(`tests/cascaded_tanks.rs` pins 0.3952 V for the single output-error model and, on the same grid, "
                  "0.3970 V for the multiple one chosen on the validation tail and 0.3524 V for the one chosen by 4-block "
                  "cross-validation (zones 9, buffer 0.5, μ 0.001), through the library with its own structure search, "
                  "nk fixed at its default 1 (it finds n=2, p=3); the bench reuses its single-model winner, searched over "
                  "nk 0..1, hence another structure and other figures.)")
            w("")
            if omg:
                w("Output-error multiple-model grid (sorted by validation J; the test set is read only for the chosen row):\n")
                w("| # | setting | validation J | fit wall |")
                w("| ---: | --- | ---: | ---: |")
                for r in sorted(omg["settings"], key=lambda r: (r["score"] if r.get("score") is not None else math.inf,
                                                                r["index"])):
                    mark = " **chosen**" if r["index"] == omg.get("chosen") else ""
                    w(f"| {r['index']}{mark} | `{oe_setting(res, name, r['options'])}` | "
                      f"{j_text(r.get('J'), unit) if r.get('J') is not None else 'unstable'} | {secs(r['wall_seconds'])} |")
                for fr in omg.get("failed", []):
                    w(f"| {fr['index']} | `{oe_setting(res, name, fr['options'])}` | failed: {fr['reason']} | |")
                w("")
            # where output error does not help (main test set); listed after the least-squares misses
            oe_main = stage_rmse(res, f"oe_{name}", main_test, unit)
            oem_main = stage_rmse(res, f"oe_multi_{name}", main_test, unit)
            for label, r, ref, ref_label in (("single", oe_main, mm_main, "the least-squares single model"),
                                             ("multiple", oem_main, mm_multi[0] if mm_multi and not mm_multi[1] else None,
                                              "the least-squares multiple model")):
                g_ = og if label == "single" else omg
                if g_ is None:
                    continue
                if r is None:
                    oe_misses.append(f"{title}: output-error {label} model: " + ("the fit failed." if label == "single"
                                     else "no setting of its grid could be fitted."))
                elif r[1]:
                    oe_misses.append(f"{title}: output-error {label} model DIVERGED on test set '{main_test}'.")
                else:
                    vs = []
                    for what, v in ((ref_label, ref), ("the published polynomial NARX", target_of(an))):
                        if v is not None:
                            vs.append(f"{'below' if r[0] < v else 'NOT below'} {what} {f(v)} {unit}")
                    if label == "multiple" and oe_main and not oe_main[1]:
                        vs.append(f"{'below' if r[0] < oe_main[0] else 'NOT below'} the output-error single model "
                                  f"{f(oe_main[0])} {unit}")
                    if any(v.startswith("NOT") for v in vs):
                        oe_misses.append(f"{title}: output-error {label} model {f(r[0])} {unit}: " + "; ".join(vs) + ".")
        pn = (an.get("polynomial_narx") or {})
        w("Published anchors (main test set):\n")
        for key, label in (("lti_arx", "LTI ARX / linear baseline"), ("polynomial_narx", "polynomial NARX"),
                           ("best_black_box", "best black-box known")):
            e = an.get(key) or {}
            w(f"* {label}: {f(e.get('rmse')) if e.get('rmse') is not None else 'no figure'} {unit if e.get('rmse') is not None else ''} — {e.get('source', 'citation not found')}")
        if an.get("context"):
            w(f"* context: {an['context']}")
        w("")
        # targets
        target = pn.get("rmse")
        if mm_main is None:
            misses.append(f"{title}: mmnarx not measured yet (pending) — target RMSE below SysIdentPy's "
                          f"{f(peer_main)} {unit} and below the polynomial NARX figure {f(target)} {unit}.")
        else:
            if peer_main is not None and not (mm_main < peer_main):
                misses.append(f"{title}: mmnarx {f(mm_main)} {unit} is NOT below SysIdentPy's {f(peer_main)} {unit}.")
            if target is not None and not (mm_main < target):
                misses.append(f"{title}: mmnarx {f(mm_main)} {unit} is NOT below the polynomial NARX figure {f(target)} {unit}.")
        if mm_multi is None and mg:
            misses.append(f"{title}: multiple-model mmnarx: no setting of its grid could be fitted.")
        elif mm_multi is not None and mm_multi[1]:
            misses.append(f"{title}: multiple-model mmnarx (chosen by validation) DIVERGED on test set '{main_test}' "
                          f"(single model {f(mm_main)} {unit}, SysIdentPy {f(peer_main)} {unit}, polynomial NARX {f(target)} {unit}).")
        elif mm_multi is not None:
            mv = mm_multi[0]
            vs = []
            if peer_main is not None:
                vs.append(f"{'below' if mv < peer_main else 'NOT below'} SysIdentPy/FROLS {f(peer_main)} {unit}")
            if target is not None:
                vs.append(f"{'below' if mv < target else 'NOT below'} the published polynomial NARX {f(target)} {unit}")
            if mm_main is not None:
                vs.append(f"{'below' if mv < mm_main else 'NOT below'} mmnarx's single model {f(mm_main)} {unit}")
            if any(v.startswith("NOT") for v in vs):
                misses.append(f"{title}: multiple-model mmnarx {f(mv)} {unit}: " + "; ".join(vs) + ".")
        if peer_main is not None and target is not None and peer_main > target:
            w(f"Note: our SysIdentPy run ({f(peer_main)} {unit}) is above the published polynomial NARX "
              f"figure ({f(target)} {unit}) with this modest grid.\n")
        misses.extend(oe_misses)

    # ------------------------------------------------------------------ synthetic
    w("## Synthetic records: scaling with N\n")
    w("System `y(k) = 0.6 y(k-1) − 0.1 y(k-2) + 0.5 u(k-1) + 0.2 u(k-1) x(k-1) + 0.1 x(k-1)^2 + e(k)`, "
      "e ~ N(0, 0.01²), multi-level u and x (`bench/synthetic.py`, seeded). Test: 10 000 rows, W = 10. "
      "The free-run RMSE floor of the true model is about 0.0120 (0.01 · the l2-norm of the impulse response of 1/(1 − 0.6q⁻¹ + 0.1q⁻²)).\n")
    w("| N | SysIdentPy RMSE | SysIdentPy final fit | SysIdentPy search | SysIdentPy peak (final / search) | chosen | "
      "mmnarx RMSE | mmnarx fit wall | mmnarx peak | speed-up (SysIdentPy search+final / mmnarx) | mmnarx chosen |")
    w("| ---: | ---: | ---: | ---: | ---: | --- | ---: | ---: | ---: | ---: | --- |")
    synth = []
    for fn in os.listdir(res) if os.path.isdir(res) else []:
        m = re.match(r"sysidentpy_synth_(\d+)\.json$", fn)
        if m:
            synth.append(int(m.group(1)))
    for fn in os.listdir(res) if os.path.isdir(res) else []:
        m = re.match(r"mmnarx_synth_(\d+)\.fit\.json$", fn)
        if m and int(m.group(1)) not in synth:
            synth.append(int(m.group(1)))
    for n in sorted(synth):
        peer = load(os.path.join(res, f"sysidentpy_synth_{n}.json"))
        ms = load(os.path.join(res, f"mmnarx_synth_{n}.test.sim.json"))
        wall, kib = mm_time(res, f"synth_{n}")
        pr = peer["final"]["tests"]["test"]["rmse"] if peer else None
        mr = ms.get("rmse") if ms else None
        ptot = (peer["search_seconds"] + peer["fit_seconds_final"]) if peer else None
        g = grid_info(res, f"synth_{n}")
        gwall = g.get("grid_wall_seconds") if g else wall
        if g:
            kib = g.get("grid_peak_rss_kib") or kib
        sp = (ptot / gwall) if (ptot and gwall) else None
        ch = peer["chosen"] if peer else None
        chs = f"ylag {ch['ylag']}, xlag {ch['xlag']}, deg {ch['degree']}, {ch['n_terms']} terms" if ch else "—"
        mf = load(os.path.join(res, f"mmnarx_synth_{n}.fit.json"))
        mmc = (f"n {mf.get('n')}, p {mf.get('p')}, nk {mf.get('nk')}, {len(mf.get('terms') or [])} terms" if mf else "—")
        w(f"| {n:,} | {f(pr)} | {secs(peer['fit_seconds_final']) if peer else '—'} | "
          f"{secs(peer['search_seconds']) if peer else '—'} | "
          f"{mib(peer['peak_rss_kib_final']) if peer else '—'} / {mib(peer['peak_rss_kib_search']) if peer else '—'} | {chs} | "
          f"{f(mr) if mr is not None else 'pending'} | {secs(gwall) if gwall is not None else 'pending'} | "
          f"{mib(kib) if kib else 'pending'} | {(f(sp, 3) + '×') if sp else '—'} | {mmc} |")
        if mr is None or gwall is None:
            misses.append(f"synthetic N={n:,}: mmnarx not measured yet (pending) — target ≥ {SPEED_TARGET:.0f}× "
                          f"faster than SysIdentPy ({secs(ptot)} search + final) at equal or better RMSE ({f(pr)}).")
        else:
            if sp is not None and sp < SPEED_TARGET:
                misses.append(f"synthetic N={n:,}: mmnarx is only {sp:.1f}× faster than SysIdentPy (target {SPEED_TARGET:.0f}×).")
            if pr is not None and mr > pr * 1.0 + 1e-12:
                misses.append(f"synthetic N={n:,}: mmnarx RMSE {mr:.6g} is worse than SysIdentPy's {pr:.6g} "
                              f"(by {100 * (mr / pr - 1):.2g} %; both at the noise floor ≈ 0.0120).")
    w("")

    # ------------------------------------------------------------------ targets
    w("## Targets missed\n")
    if misses:
        for m in misses:
            w(f"* {m}")
    else:
        w("* None: every target is met.")
    w("")
    # ------------------------------------------------------------------ commands
    w("## Commands\n")
    w("```sh\nbench/run.sh            # full run\nbench/run.sh --quick    # Cascaded Tanks, EMPS, N <= 1e5\n```\n")
    w("Per-tool command lines of this run:\n")
    w("```")
    for fn in sorted(os.listdir(res)) if os.path.isdir(res) else []:
        if fn.startswith("sysidentpy_") and fn.endswith(".json"):
            d = load(os.path.join(res, fn))
            if d and d.get("command"):
                w(d["command"].replace(" --out ", " --out "))
    w("```")
    w("mmnarx: for every setting of the set's grid (table at the top of `bench/run.sh`): "
      "`mmnarx fit --data TRAIN --y y --u u <base range> <grid setting> --validation-fraction 0.3 --out MODEL.json --json` "
      "under `/usr/bin/time -f '%e %M'`; the setting with the smallest validation `J` of its fit JSON is chosen, then "
      "`mmnarx simulate --model MODEL.json --data TEST --skip W --json` per test set. Chosen command lines:\n")
    w("```")
    for name, *_ in (REAL + [(f"multi_{n}",) for n, *_ in REAL] + [(f"oe_{n}",) for n, *_ in REAL]
                     + [(f"oe_multi_{n}",) for n, *_ in REAL] + [(f"synth_{n}",) for n in sorted(synth)]):
        g = grid_info(res, name)
        if g and g.get("chosen") is not None:
            opts = next(r["options"] for r in g["settings"] if r["index"] == g["chosen"])
            w(f"{name}: mmnarx fit --y y --u u {opts} --validation-fraction 0.3")
    w("```")
    with open(a.out, "w") as fh:
        fh.write("\n".join(L) + "\n")
    print(f"report: wrote {a.out}")


if __name__ == "__main__":
    main()
