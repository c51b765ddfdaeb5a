#!/usr/bin/env python3
"""SysIdentPy (FROLS polynomial NARX) peer for the mmnarx benchmark.

Protocol (bench/README.md, "The contest protocol"; the same as mmnarx's grid, so the columns of
bench/RESULTS.md compare like with like):

* Settings search on the TRAINING record only, once per validation tail f in
  --validation-fractions: the last f of the record is the validation tail, the rest the
  estimation part. For every (ylag, xlag, degree) of the grid, FROLS is run once on the estimation
  part with n_terms = --max-terms; FROLS is greedy and deterministic, so the model FROLS returns
  for n_terms = k is the first k terms of that run, and every k in --term-counts is evaluated as
  that prefix (least-squares re-estimate of the k parameters on the estimation part, what
  sysidentpy's LeastSquares estimator does). Each candidate is scored by its FREE-RUN simulation
  RMSE on the validation tail (rows after the largest lag of the whole grid, so every candidate is
  scored on the same rows); a non-finite simulation scores +inf. The candidates' free runs use
  batch_simulate (all prefixes of one FROLS run at once, vectorised), checked against
  sysidentpy's predict() on every tail's winner (search "check_max_abs_diff").
* "aic" pick: the same FROLS runs with n_terms chosen by sysidentpy's own rule of
  FROLS(order_selection=True, info_criteria="aic"): AIC(k) = N ln var(e_k) + 2k over
  k = 1..max_terms on the estimation part, the first k after which AIC rises
  (sysidentpy's get_min_info_value); the lags and degree still by the validation tail.
* --input-now: the input column shifted by one sample, u'(k) = u(k+1) (the last row repeats; no
  regressor reads it), so lags 1..xlag of u' are u(k) .. u(k-xlag+1): the model reads u(k).
* Each pick is refitted with sysidentpy's own FROLS(n_terms=k, order_selection=False,
  estimator=LeastSquares()) on the WHOLE training record ("final"). The test sets are never
  looked at before this point.
* Free-run simulation on each test set with sysidentpy's predict(X, y, steps_ahead=None).
  sysidentpy uses y[:max_lag] of the y it is given as the initial condition (and returns them
  unchanged as the first max_lag outputs), then simulates from the input alone. To start from
  exactly the first s = max(W, max_lag) measured test outputs, we pass rows s-max_lag .. end of
  the test record; the simulated output starts at row s and the RMSE is over rows s .. end only
  (the mmnarx simulate contract: the first max(W, largest lag) rows are not scored).
* "time": one final fit of given settings in a fresh process under a BLAS thread limit
  (threadpoolctl), its in-process wall time; bench/run.sh alternates it with mmnarx's fit.

The search and the final fits each run in a fresh child process, so ru_maxrss (peak resident set
of that process, Linux: KiB) is the peak of that phase alone: numbers include the Python
interpreter, numpy/sysidentpy import and the data (reported separately as baseline_rss).
"""

from __future__ import annotations

import argparse
import copy
import gzip
import json
import math
import os
import platform
import resource
import subprocess
import sys
import time
import warnings

import numpy as np


def die(msg: str) -> None:
    print(f"sysidentpy_peer: error: {msg}", file=sys.stderr)
    sys.exit(2)


def load_csv(path: str, cols: list[str], max_rows: int | None = None) -> np.ndarray:
    if not os.path.exists(path):
        die(f"data file not found: {path}")
    opener = gzip.open if path.endswith(".gz") else open
    with opener(path, "rt") as f:
        header = f.readline().strip().split(",")
        missing = [c for c in cols if c not in header]
        if missing:
            die(f"{path}: columns {missing} not in header {header}")
        idx = [header.index(c) for c in cols]
        data = np.loadtxt(f, delimiter=",", usecols=idx, ndmin=2, max_rows=max_rows)
    if not np.all(np.isfinite(data)):
        die(f"{path}: non-finite values in columns {cols}")
    return data


def maxrss_kib() -> int:
    return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)


def make_model(ylag: int, xlag: int, degree: int, n_terms: int, n_inputs: int):
    from sysidentpy.basis_function import Polynomial
    from sysidentpy.model_structure_selection import FROLS
    from sysidentpy.parameter_estimation import LeastSquares

    xl = xlag if n_inputs == 1 else [list(range(1, xlag + 1)) for _ in range(n_inputs)]
    return FROLS(
        ylag=ylag,
        xlag=xl,
        order_selection=False,
        n_terms=n_terms,
        estimator=LeastSquares(),
        basis_function=Polynomial(degree=degree),
        model_type="NARMAX",  # with a plain LeastSquares estimator (unbiased=False): a NARX model
    )


def simulate(model, X: np.ndarray, y: np.ndarray, start: int) -> np.ndarray:
    """Free-run from the measured outputs y[start-max_lag:start]; returns yhat for rows start..end."""
    L = model.max_lag
    if start < L:
        raise ValueError("start < max_lag")
    Xs, ys = X[start - L :], np.asarray(y[start - L :]).reshape(-1, 1)
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yhat = model.predict(X=Xs, y=ys, steps_ahead=None)
    yhat = np.asarray(yhat).reshape(-1)
    assert yhat.shape[0] == Xs.shape[0]
    # the first L outputs sysidentpy returns are the initial condition, copied: drop them
    return yhat[L:]


def independent_simulation(model, X: np.ndarray, y: np.ndarray, start: int) -> np.ndarray:
    """Free-run simulation written from the model's term codes alone (code 1000*s + lag: s = 1 is
    the output, s = 2.. the inputs in column order; 0 = constant), rows < start take the measured y.
    Used to check that sysidentpy's predict() does what the protocol says."""
    terms = []
    for code, th in zip(model.final_model, np.asarray(model.theta).reshape(-1)):
        fac = [divmod(int(c), 1000) for c in code if int(c) != 0]
        terms.append((float(th), fac))
    yh = np.array(y, dtype=float)
    for k in range(start, len(yh)):
        v = 0.0
        for th, fac in terms:
            p = th
            for sig, lag in fac:
                p *= yh[k - lag] if sig == 1 else X[k - lag, sig - 2]
            v += p
        yh[k] = v
        if not math.isfinite(v):
            yh[k:] = np.inf
            break
    return yh[start:]


def rmse(a: np.ndarray, b: np.ndarray) -> float:
    with np.errstate(all="ignore"):
        r = float(np.sqrt(np.mean((a - b) ** 2)))
    return r if math.isfinite(r) else float("inf")


def regressor_columns(model, X: np.ndarray, y: np.ndarray, pivots) -> np.ndarray:
    """The regressor matrix of the given pivots (columns in the given order), as sysidentpy builds it."""
    from sysidentpy.utils.information_matrix import build_lagged_matrix

    lagged = build_lagged_matrix(X, y, model.xlag, model.ylag, model.model_type)
    return model.basis_function.transform(
        lagged, model.max_lag, model.ylag, model.xlag, model.model_type, predefined_regressors=pivots
    )


def batch_simulate(codes, thetas: np.ndarray, X: np.ndarray, y: np.ndarray, start: int) -> np.ndarray:
    """Free runs of K models sharing one term list (codes as in independent_simulation), the
    parameters of model i in thetas[i] (zero for the terms it does not use); rows < start take the
    measured y. Returns yhat of shape (K, len(y) - start); a run that overflows becomes non-finite."""
    K = thetas.shape[0]
    fac = [[divmod(int(c), 1000) for c in code if int(c) != 0] for code in codes]
    ylags = sorted({lag for f in fac for sig, lag in f if sig == 1})
    xcols = sorted({(sig, lag) for f in fac for sig, lag in f if sig != 1})
    # V columns: 0 = the constant 1, then the output lags, then the input (signal, lag) pairs
    col = {("y", lag): 1 + i for i, lag in enumerate(ylags)}
    col.update({("x", sl): 1 + len(ylags) + i for i, sl in enumerate(xcols)})
    width = max(3, max((len(f) for f in fac), default=0))
    idx = np.zeros((len(fac), width), dtype=int)
    for t, f in enumerate(fac):
        for j, (sig, lag) in enumerate(f):
            idx[t, j] = col[("y", lag)] if sig == 1 else col[("x", (sig, lag))]
    n = len(y)
    yh = np.tile(np.asarray(y, dtype=float), (K, 1))
    V = np.ones((K, 1 + len(ylags) + len(xcols)))
    ylag_arr = np.array(ylags, dtype=int)
    with np.errstate(all="ignore"):
        for k in range(start, n):
            if ylags:
                V[:, 1 : 1 + len(ylags)] = yh[:, k - ylag_arr]
            for i, (sig, lag) in enumerate(xcols):
                V[:, 1 + len(ylags) + i] = X[k - lag, sig - 2]
            P = V[:, idx[:, 0]]
            for j in range(1, width):
                P = P * V[:, idx[:, j]]
            yh[:, k] = np.einsum("kt,kt->k", P, thetas)
    return yh[:, start:]


def prefix_fits(psi: np.ndarray, target: np.ndarray, kmax: int):
    """Least-squares parameters of every prefix psi[:, :k], k = 1..kmax, from one QR decomposition
    (psi = Q R: theta_k = R_k^-1 Q_k' target), and sysidentpy's FROLS(order_selection=True,
    info_criteria="aic") model size on them: AIC(k) = N ln var(e_k) + 2k (var with ddof = 1) and its
    rule get_min_info_value (the first k after which AIC rises). Returns (thetas, k_aic), thetas[k-1]
    the k parameters of prefix k zero-padded to kmax."""
    from scipy.linalg import solve_triangular
    from sysidentpy.model_structure_selection.ofr_base import aic, get_min_info_value

    Q, R = np.linalg.qr(psi[:, :kmax])
    c = Q.T @ target
    e = target.astype(float).copy()
    thetas = np.zeros((kmax, kmax))
    vals = np.empty(kmax)
    for k in range(1, kmax + 1):
        thetas[k - 1, :k] = solve_triangular(R[:k, :k], c[:k])
        e -= Q[:, k - 1] * c[k - 1]
        vals[k - 1] = aic(k, len(target), float(np.var(e, ddof=1)))
    return thetas, int(get_min_info_value(vals))


def load_xy(a, path: str, max_rows: int | None = None):
    D = load_csv(path, [a.y] + a.u, max_rows=max_rows)
    y, X = D[:, 0], D[:, 1:]
    if a.input_now:
        X = np.vstack([X[1:], X[-1:]])
    return y, X


# --------------------------------------------------------------------------------------------
def search_tail(a, y: np.ndarray, X: np.ndarray, frac: float, Lgrid: int) -> dict:
    n = len(y)
    n_val = int(round(frac * n))
    n_est = n - n_val
    if n_val <= Lgrid + 10:
        die(f"validation tail of {n_val} rows too short for lags up to {Lgrid}")
    Xe, ye, Xv, yv = X[:n_est], y[:n_est].reshape(-1, 1), X[n_est:], y[n_est:]
    cands, aic_cands, failed = [], [], []
    t_frols = t_sim = 0.0
    runs = {}
    for degree in a.degrees:
        for ylag in a.ylags:
            for xlag in a.xlags:
                t0 = time.perf_counter()
                m = make_model(ylag, xlag, degree, 1, X.shape[1])
                n_reg = m.regressor_space(X.shape[1]).shape[0]  # size of the candidate set
                kmax = min(a.max_terms, n_reg)
                m.n_terms = kmax
                try:
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore")
                        m.fit(X=Xe, y=ye)
                except (ValueError, np.linalg.LinAlgError, FloatingPointError) as e:
                    t_frols += time.perf_counter() - t0
                    failed.append(dict(ylag=ylag, xlag=xlag, degree=degree, reason=str(e)))
                    continue
                t_run = time.perf_counter() - t0
                t_frols += t_run
                psi = regressor_columns(m, Xe, ye, m.pivv[:kmax])
                target = ye[m.max_lag :, 0]
                all_thetas, k_aic = prefix_fits(psi, target, kmax)
                ks = sorted(set(min(k, kmax) for k in a.term_counts) | {k_aic})
                thetas = all_thetas[[k - 1 for k in ks]]
                t1 = time.perf_counter()
                yh = batch_simulate(m.final_model[:kmax], thetas, Xv, yv, Lgrid)
                t_sim += time.perf_counter() - t1
                runs[(ylag, xlag, degree)] = (m, ks, thetas)
                for r, k in enumerate(ks):
                    c = dict(ylag=ylag, xlag=xlag, degree=degree, n_terms=k, val_rmse=rmse(yh[r], yv[Lgrid:]),
                             n_regressors=int(n_reg), frols_seconds=round(t_run, 4))
                    if k in a.term_counts or k == kmax:
                        cands.append(c)
                    if k == k_aic:
                        aic_cands.append(c)
    if not cands:
        die("every FROLS run failed")
    best = min(cands, key=lambda c: (c["val_rmse"], c["n_terms"]))
    best_aic = min(aic_cands, key=lambda c: (c["val_rmse"], c["n_terms"]))
    checks = {}
    for label, b in (("val", best), ("aic", best_aic)):
        if not math.isfinite(b["val_rmse"]):
            continue
        m, ks, thetas = runs[(b["ylag"], b["xlag"], b["degree"])]
        mk = copy.copy(m)
        mk.final_model = m.final_model[: b["n_terms"]].copy()
        mk.theta = thetas[ks.index(b["n_terms"]), : b["n_terms"]].reshape(-1, 1)
        ref = simulate(mk, Xv, yv, Lgrid)
        mine = batch_simulate(mk.final_model, mk.theta.reshape(1, -1), Xv, yv, Lgrid)[0]
        with np.errstate(all="ignore"):
            checks[label] = float(np.max(np.abs(ref - mine)))
    key = ("ylag", "xlag", "degree", "n_terms")
    return dict(
        validation_fraction=frac, n_est=n_est, n_val=n_val, val_scored_from_row=Lgrid,
        best={k: best[k] for k in key}, best_val_rmse=best["val_rmse"],
        aic_best={k: best_aic[k] for k in key}, aic_val_rmse=best_aic["val_rmse"],
        check_max_abs_diff=checks, frols_seconds=t_frols, simulate_seconds=t_sim,
        frols_runs=len(runs), failed_frols=failed,
        candidates_scored=len(cands), candidates_diverged=sum(not math.isfinite(c["val_rmse"]) for c in cands),
        candidates=cands if abs(frac - a.main_fraction) < 1e-9 else None,
    )


def cmd_search(a) -> dict:
    from threadpoolctl import threadpool_limits

    t_all = time.perf_counter()
    threadpool_limits(limits=a.threads)
    y, X = load_xy(a, a.train)
    Lgrid = max(max(a.ylags), max(a.xlags))
    baseline = maxrss_kib()
    tails = {}
    for frac in a.validation_fractions:
        tails[f"{frac:g}"] = search_tail(a, y, X, frac, Lgrid)
        t = tails[f"{frac:g}"]
        print(f"  tail {frac:g}: best {t['best']} val RMSE {t['best_val_rmse']:.6g}; FROLS {t['frols_seconds']:.1f} s, "
              f"simulation {t['simulate_seconds']:.1f} s", file=sys.stderr, flush=True)
    return dict(
        tails=tails, n_train=len(y), search_seconds=time.perf_counter() - t_all,
        search_peak_rss_kib=maxrss_kib(), search_baseline_rss_kib=baseline,
    )


def timed_fit(s: dict, X: np.ndarray, y: np.ndarray):
    """sysidentpy's FROLS with the settings s fitted on the whole record; (model, wall seconds)."""
    m = make_model(s["ylag"], s["xlag"], s["degree"], s["n_terms"], X.shape[1])
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m.fit(X=X, y=y.reshape(-1, 1))
    return m, time.perf_counter() - t0


def load_tests(specs: list[str], loader) -> list:
    """(name, path, W, y, inputs) per NAME=PATH:W[:ROWS] spec, the columns read by loader(path, rows)."""
    out = []
    for spec in specs:
        name, path, W, rows = parse_test(spec)
        out.append((name, path, W) + tuple(loader(path, rows)))
    return out


def cmd_final(a) -> dict:
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=a.threads)
    picks = json.loads(a.settings)
    y, X = load_xy(a, a.train)
    tests = load_tests(a.test, lambda path, rows: load_xy(a, path, max_rows=rows))
    baseline = maxrss_kib()
    fits = {}
    for label, s in picks.items():
        key = json.dumps(s, sort_keys=True)
        if key in fits:
            fits[key]["labels"].append(label)
            continue
        m, fit_s = timed_fit(s, X, y)
        out_tests = {}
        for name, path, W, yt, Xt in tests:
            start = max(W, m.max_lag)
            t1 = time.perf_counter()
            yh = simulate(m, Xt, yt, start)
            sim_s = time.perf_counter() - t1
            e = yt[start:] - yh
            # independent check of sysidentpy's simulation: re-simulate from the term codes
            chk = independent_simulation(m, Xt, yt, start)
            with np.errstate(all="ignore"):
                sim_diff = float(np.max(np.abs(chk - yh))) if len(yh) else 0.0
            r = rmse(yh, yt[start:])
            sd = float(np.std(yt[start:]))
            out_tests[name] = dict(
                file=os.path.basename(path), rows_used=len(yt), init_window=W, scored_from_row=start,
                samples=int(len(e)), rmse=r, rmse_unit=r * a.unit_scale, unit=a.unit,
                max_abs_error=float(np.max(np.abs(e))) if math.isfinite(r) else float("inf"),
                nrmse=r / sd if sd > 0 else None, simulate_seconds=sim_s,
                independent_simulation_max_abs_diff=sim_diff,
            )
        terms = [dict(code=[int(c) for c in code], theta=float(th))
                 for code, th in zip(m.final_model, np.asarray(m.theta).reshape(-1))]
        fits[key] = dict(labels=[label], settings=s, max_lag=int(m.max_lag), fit_seconds=fit_s,
                         tests=out_tests, terms=terms)
    by_label = {lab: f for f in fits.values() for lab in f["labels"]}
    return dict(picks=by_label, final_peak_rss_kib=maxrss_kib(), baseline_rss_kib=baseline)


def cmd_time(a) -> dict:
    from threadpoolctl import threadpool_limits

    s = json.loads(a.settings)
    y, X = load_xy(a, a.train)
    with threadpool_limits(limits=a.threads):
        _, sec = timed_fit(s, X, y)
    return dict(settings=s, threads=a.threads, fit_seconds=sec, peak_rss_kib=maxrss_kib())


def parse_test(spec: str):
    # NAME=PATH:W[:ROWS]
    if "=" not in spec:
        die(f"--test {spec!r}: expected NAME=PATH:W[:ROWS]")
    name, rest = spec.split("=", 1)
    parts = rest.split(":")
    if len(parts) not in (2, 3):
        die(f"--test {spec!r}: expected NAME=PATH:W[:ROWS]")
    rows = int(parts[2]) if len(parts) == 3 else None
    return name, parts[0], int(parts[1]), rows


def ints(s: str) -> list[int]:
    return [int(v) for v in s.split(",") if v]


def floats(s: str) -> list[float]:
    return [float(v) for v in s.split(",") if v]


def child(argv: list[str]) -> dict:
    p = subprocess.run([sys.executable, os.path.abspath(__file__)] + argv, stdout=subprocess.PIPE)
    if p.returncode != 0:
        die(f"child {argv[0]} failed with exit code {p.returncode}")
    return json.loads(p.stdout.decode().strip().splitlines()[-1])


def cmd_run(a, raw: list[str]) -> dict:
    import sysidentpy

    try:
        import threadpoolctl

        blas = [dict(api=i.get("internal_api"), threads=i.get("num_threads"), arch=i.get("architecture"),
                     version=i.get("version")) for i in threadpoolctl.threadpool_info()]
    except ImportError:
        blas = None
    t0 = time.perf_counter()
    base = [x for x in raw if x not in ("run",)]
    search = child(["search"] + strip_out(base))
    picks = {}
    for frac, t in search["tails"].items():
        if math.isfinite(t["best_val_rmse"]):
            picks[f"val@{frac}"] = t["best"]
        if math.isfinite(t["aic_val_rmse"]):
            picks[f"aic@{frac}"] = t["aic_best"]
    if not picks:
        die("every candidate's validation simulation diverged")
    final = child(["final", "--settings", json.dumps(picks)] + strip_out(base))
    total = time.perf_counter() - t0
    main = search["tails"][f"{a.main_fraction:g}"]
    return dict(
        tool="sysidentpy", tool_version=sysidentpy.__version__, numpy_version=np.__version__,
        python=platform.python_version(), name=a.name, blas=blas, input_now=a.input_now,
        command="python bench/peers/sysidentpy_peer.py " + " ".join(raw),
        method="FROLS polynomial NARX (LeastSquares), settings by validation free-run RMSE",
        grid=dict(ylags=a.ylags, xlags=a.xlags, degrees=a.degrees, term_counts=a.term_counts,
                  max_terms=a.max_terms, validation_fractions=a.validation_fractions,
                  main_fraction=a.main_fraction),
        chosen=main["best"], validation_rmse=main["best_val_rmse"],
        search=search, final=final,
        search_seconds=search["search_seconds"],
        peak_rss_kib_final=final["final_peak_rss_kib"], peak_rss_kib_search=search["search_peak_rss_kib"],
        wall_seconds_total=total,
    )


def strip_out(argv: list[str]) -> list[str]:
    out, skip = [], False
    for x in argv:
        if skip:
            skip = False
            continue
        if x == "--out":
            skip = True
            continue
        out.append(x)
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("mode", choices=["run", "search", "final", "time"])
    p.add_argument("--name", default="dataset")
    p.add_argument("--train", required=True)
    p.add_argument("--test", action="append", default=[], help="NAME=PATH:W[:ROWS] (repeatable)")
    p.add_argument("--y", default="y")
    p.add_argument("--u", action="append", default=None, help="input column (repeatable)")
    p.add_argument("--ylags", type=ints, default=[1, 2, 3, 4, 6, 8, 10])
    p.add_argument("--xlags", type=ints, default=[1, 2, 3, 4, 6, 8, 10])
    p.add_argument("--degrees", type=ints, default=[2, 3])
    p.add_argument("--term-counts", type=ints, default=[2, 3, 4, 5, 6, 8, 10, 12, 15, 20, 25, 30, 35, 40])
    p.add_argument("--max-terms", type=int, default=40)
    p.add_argument("--validation-fractions", type=floats, default=[0.3], help="validation tails, e.g. 0.2,0.3")
    p.add_argument("--main-fraction", type=float, default=0.3, help="the tail of the headline pick")
    p.add_argument("--input-now", action="store_true", help="shift the input by one sample: the model reads u(k)")
    p.add_argument("--threads", type=int, default=1, help="BLAS threads (threadpoolctl) of search, final and time")
    p.add_argument("--unit-scale", type=float, default=1.0, help="factor from data unit to reporting unit")
    p.add_argument("--unit", default="")
    p.add_argument("--settings", default=None)
    p.add_argument("--out", default=None)
    a = p.parse_args()
    if a.u is None:
        a.u = ["u"]
    if not all(0 < f < 1 for f in a.validation_fractions):
        die("--validation-fractions must be in (0, 1)")
    if not any(abs(f - a.main_fraction) < 1e-9 for f in a.validation_fractions):
        die("--main-fraction must be one of --validation-fractions")
    if a.mode == "search":
        res = cmd_search(a)
    elif a.mode == "time":
        if not a.settings:
            die("time needs --settings")
        res = cmd_time(a)
    elif a.mode == "final":
        if not a.settings:
            die("final needs --settings")
        if not a.test:
            die("final needs at least one --test")
        res = cmd_final(a)
    else:
        if not a.test:
            die("run needs at least one --test")
        res = cmd_run(a, sys.argv[1:])
    txt = json.dumps(res, default=float)
    if a.out:
        os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
        with open(a.out, "w") as f:
            f.write(json.dumps(res, indent=1, default=float) + "\n")
    print(txt)


if __name__ == "__main__":
    main()
