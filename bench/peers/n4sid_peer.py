#!/usr/bin/env python3
"""N4SID (nfoursid, linear state-space) peer for the mmnarx benchmark.

The model: x(k+1) = A x(k) + B u(k), y(k) = C x(k) + D u(k), identified by nfoursid's N4SID
(NFourSID(...).subspace_identification(), then system_identification(rank=n)), its SVDs taken in
economy size (economy_svd_decomposition).

Protocol (bench/README.md, "The contest protocol"), per validation tail f in
--validation-fractions: the grid block rows i x order n (n <= i, single output) is fitted on the
rows before the tail and scored by the free-run RMSE on the tail after its first --init-rows rows;
the smallest wins (ties: the smaller order), is refitted on the whole training record and
simulated on each test set. A free run starts from the initial state x0 fitted by least squares to
the measured outputs of the initialisation rows (y(k) - y_forced(k) = C A^k x0, k < W, the forced
response y_forced from x = 0), and is scored from row W on: the initialisation window of the
other tools. A non-finite free run scores +inf.
--delay-input: the input delayed by one sample (u(k-1), u(-1) = u(0)), so D multiplies u(k-1) and
the model does not read u(k).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import warnings

import numpy as np

from sysidentpy_peer import die, floats, ints, load_csv, load_tests, maxrss_kib, rmse


def load_yu(a, path: str, max_rows: int | None = None):
    D = load_csv(path, [a.y, a.u], max_rows=max_rows)
    y, u = D[:, 0], D[:, 1]
    if a.delay_input:
        u = np.concatenate([u[:1], u[:-1]])
    return y, u


def economy_svd_decomposition(matrix: np.ndarray):
    """nfoursid's Utils.eigenvalue_decomposition with the economy SVD: the same leading singular
    values and vectors (all that nfoursid reads of it, after reduce_decomposition), without the
    N x N right factor its full SVD builds for an i x N observability matrix (17 000 rows: 2 GB)."""
    from nfoursid.utils import Decomposition

    u, s, vh = np.linalg.svd(matrix, full_matrices=False)
    return Decomposition(u, np.diag(s), vh)


class Subspace:
    """One N4SID decomposition (block rows i) of a record; models of any order n <= i from it."""

    def __init__(self, y: np.ndarray, u: np.ndarray, block_rows: int):
        import pandas as pd
        from nfoursid.nfoursid import NFourSID
        from nfoursid.utils import Utils

        Utils.eigenvalue_decomposition = staticmethod(economy_svd_decomposition)

        self.n4 = NFourSID(pd.DataFrame({"y": y, "u": u}), output_columns=["y"], input_columns=["u"],
                           num_block_rows=block_rows)
        self.n4.subspace_identification()

    def model(self, order: int):
        ss, _ = self.n4.system_identification(rank=order)
        return ss.a, ss.b, ss.c, ss.d


def free_run(abcd, u: np.ndarray, y: np.ndarray, w: int) -> np.ndarray:
    """Free-run output for rows w..end from x0 fitted to y[:w] (see the module docstring)."""
    A, B, C, D = abcd
    n = A.shape[0]
    N = len(u)
    Bu = B[:, 0][None, :] * u[:, None]
    du = D[0, 0] * u
    c = C[0]
    out = np.empty(N)
    with np.errstate(all="ignore"):
        # forced response from x = 0 and the observability rows C A^k over the window
        x = np.zeros(n)
        obs = np.empty((w, n))
        ca = c.copy()
        for k in range(w):
            out[k] = c @ x + du[k]
            obs[k] = ca
            x = A @ x + Bu[k]
            ca = ca @ A
        x0, *_ = np.linalg.lstsq(obs, y[:w] - out[:w], rcond=None)
        x = x0
        for k in range(N):
            out[k] = c @ x + du[k]
            x = A @ x + Bu[k]
            if k % 256 == 0 and not np.all(np.isfinite(x)):
                out[k:] = np.inf
                break
    return out[w:]


def search_tail(a, y, u, frac: float) -> dict:
    n_val = int(round(frac * len(y)))
    n_est = len(y) - n_val
    yv, uv = y[n_est:], u[n_est:]
    cands, failed = [], []
    for i in a.block_rows:
        try:
            sub = Subspace(y[:n_est], u[:n_est], i)
        except (ValueError, np.linalg.LinAlgError) as e:
            failed.append(dict(block_rows=i, reason=str(e)))
            continue
        for order in a.orders:
            if order > i:
                continue
            try:
                abcd = sub.model(order)
            except (ValueError, np.linalg.LinAlgError) as e:
                failed.append(dict(block_rows=i, order=order, reason=str(e)))
                continue
            r = rmse(free_run(abcd, uv, yv, a.init_rows), yv[a.init_rows :])
            cands.append(dict(block_rows=i, order=order, val_rmse=r))
    if not cands:
        die("every N4SID fit failed")
    best = min(cands, key=lambda c: (c["val_rmse"], c["order"], c["block_rows"]))
    return dict(validation_fraction=frac, n_est=n_est, n_val=n_val, best={k: best[k] for k in ("block_rows", "order")},
                best_val_rmse=best["val_rmse"], candidates=cands, failed=failed,
                candidates_diverged=sum(not math.isfinite(c["val_rmse"]) for c in cands))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--name", default="dataset")
    p.add_argument("--train", required=True)
    p.add_argument("--test", action="append", default=[], help="NAME=PATH:W[:ROWS] (repeatable)")
    p.add_argument("--y", default="y")
    p.add_argument("--u", default="u")
    p.add_argument("--block-rows", type=ints, default=[5, 10, 20])
    p.add_argument("--orders", type=ints, default=list(range(1, 11)))
    p.add_argument("--init-rows", type=int, default=10, help="rows of the validation tail that fit x0")
    p.add_argument("--validation-fractions", type=floats, default=[0.3])
    p.add_argument("--main-fraction", type=float, default=0.3)
    p.add_argument("--delay-input", action="store_true", help="the input delayed by one sample: no u(k)")
    p.add_argument("--unit-scale", type=float, default=1.0)
    p.add_argument("--unit", default="")
    p.add_argument("--out", required=True)
    a = p.parse_args()
    if not a.test:
        die("needs at least one --test")
    if not any(abs(f - a.main_fraction) < 1e-9 for f in a.validation_fractions):
        die("--main-fraction must be one of --validation-fractions")
    import nfoursid  # noqa: F401  (fail here, before the search, if the venv lacks it)
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1)  # as the SysIdentPy search (bench/README.md: 2 threads are slower here)

    warnings.simplefilter("ignore")
    y, u = load_yu(a, a.train)
    tests = load_tests(a.test, lambda path, rows: load_yu(a, path, max_rows=rows))
    t0 = time.perf_counter()
    tails = {f"{f:g}": search_tail(a, y, u, f) for f in a.validation_fractions}
    search_s = time.perf_counter() - t0
    picks = {}
    for frac, t in tails.items():
        if not math.isfinite(t["best_val_rmse"]):
            continue
        key = (t["best"]["block_rows"], t["best"]["order"])
        if key not in picks:
            t1 = time.perf_counter()
            abcd = Subspace(y, u, key[0]).model(key[1])
            fit_s = time.perf_counter() - t1
            res = {}
            for name, path, w, yt, ut in tests:
                r = rmse(free_run(abcd, ut, yt, w), yt[w:])
                res[name] = dict(file=os.path.basename(path), init_window=w, scored_from_row=w,
                                 samples=int(len(yt) - w), rmse=r, rmse_unit=r * a.unit_scale, unit=a.unit)
            picks[key] = dict(settings=t["best"], fit_seconds=fit_s, labels=[], tests=res,
                              max_abs_eig=float(np.max(np.abs(np.linalg.eigvals(abcd[0])))))
        picks[key]["labels"].append(f"val@{frac}")
    by_label = {lab: pk for pk in picks.values() for lab in pk["labels"]}
    main_t = tails[f"{a.main_fraction:g}"]
    out = dict(tool="nfoursid", name=a.name, delay_input=a.delay_input,
               grid=dict(block_rows=a.block_rows, orders=a.orders, init_rows=a.init_rows,
                         validation_fractions=a.validation_fractions),
               chosen=main_t["best"], validation_rmse=main_t["best_val_rmse"], tails=tails, picks=by_label,
               search_seconds=search_s, peak_rss_kib=maxrss_kib())
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    with open(a.out, "w") as f:
        f.write(json.dumps(out, indent=1, default=float) + "\n")
    print(json.dumps({"chosen": out["chosen"], "validation_rmse": out["validation_rmse"]}), file=sys.stderr)


if __name__ == "__main__":
    main()
