#!/usr/bin/env bash
# Side-by-side benchmark: mmnarx vs SysIdentPy (FROLS polynomial NARX) and N4SID (nfoursid).
#
#   bench/run.sh [--quick] [--peer-only] [--mmnarx-only]
#
# Builds mmnarx (cargo build --release), sets up the peer venv (bench/peers/setup.sh), runs every
# tool on every data set of bench/data and on the synthetic records, collects JSON under
# target/bench-results/, and writes bench/RESULTS.md (bench/report.py). The protocol is declared in
# bench/README.md ("The contest protocol").
# Per real set and variant (without u(k), then with u(k)): SysIdentPy (validation tails 20..35 %),
#   mmnarx's single-model grid, N4SID (the same tails), mmnarx's multiple-model grid (MULTI_*), the
#   output-error stage (OE_*), `mmnarx fit --auto`, mmnarx's grid again on the 20, 25, 35 % tails,
#   then the final fits timed alternately (mmnarx, SysIdentPy at 1 and 2 BLAS threads; TIME_*).
# --quick: Cascaded Tanks (everything) and EMPS with the peer's lags narrowed to 1..4, without the
#   multiple-model, output-error multiple-model and --auto stages, its row with u(k) on the 30 % tail
#   only; no synthetic records (< 10 min).
# --mmnarx-only: reruns only mmnarx and merges with the peer results already in the results dir;
#   --peer-only the converse.
# The mmnarx binary is taken from cargo's target directory (honours CARGO_TARGET_DIR).
# Env: BENCH_RESULTS, BENCH_WORK, BENCH_REPORT override target/bench-results, target/bench-work and
#   bench/RESULTS.md (e.g. to check --quick without overwriting the full run).
# Honest by construction: every tool gets the same training file and the same test files, is scored
# on the same rows (after max(W, largest lag)), and chooses its settings on the training record only.
# Nothing here reads outside the repository.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"

quick=0; run_peer=1; run_mm=1
for a in "$@"; do
    case "$a" in
        --quick) quick=1 ;;
        --peer-only) run_mm=0 ;;
        --mmnarx-only) run_peer=0 ;;
        -h|--help) sed -n '2,23p' "$0"; exit 0 ;;
        *) echo "run.sh: error: unknown option '$a' (use --quick, --peer-only, --mmnarx-only)" >&2; exit 2 ;;
    esac
done

res="${BENCH_RESULTS:-target/bench-results}"     # overridable, e.g. to check --quick without touching the full run
work="${BENCH_WORK:-target/bench-work}"
report_out="${BENCH_REPORT:-bench/RESULTS.md}"
mkdir -p "$res" "$work"
log() { echo "[bench $(date +%H:%M:%S)] $*" >&2; }

# ---------------------------------------------------------------------------------------------
# Configuration table (the only per-data-set choices; none of them looks at a test set).
#   name | train | tests (NAME=FILE:W[:ROWS], ';'-separated) | unit | scale to unit | quick? |
#   peer grid (ylags/xlags/degrees/term counts) | mmnarx fit options (search RANGES: mmnarx picks
#   within them on its validation tail)
# quick?: 0 = not in --quick, 1 = in --quick with every stage, 2 = in --quick with QUICK_PEER_LAGS
#   for SysIdentPy and the single-model and output-error single stages only.
# Peer grid (bench/README.md): lags 1, 2, 3, 4, 6, 8, 10, degree 2 and 3, up to 40 terms.
# mmnarx: the last field is the base search range (mmnarx picks n, p, nk inside it on its validation
# tail; the variant replaces --nk: 0..1 with u(k), 1 without); MM_GRID below adds a small grid of
# further settings per set. The choice rule (mm_choose): every grid setting is fitted with
# `mmnarx fit --validation-fraction F`, the setting with the smallest validation J reported by the
# fit JSON wins (ties: the earlier, simpler setting); only the winner is simulated on the test
# set(s). No test set is read before the choice.
# Base ranges: n, p up to 4 (Cascaded Tanks); EMPS p up to 6, Silverbox n, p up to 6
# (wider ranges lowered the validation J there: EMPS 2.10 -> 2.0 mm, Silverbox 0.49 -> 0.37 mV; tried
# on validation only); Wiener-Hammerstein up to 6 (1..10 gained < 0.3 % validation J).
D=bench/data
SB_ARROW32="$work/silverbox_test_arrow_noextrap.csv.gz"   # first 32000 rows of test_arrow (made below)
PEER_LAGS=1,2,3,4,6,8,10
PEER_TERMS=2,3,4,5,6,8,10,12,15,20,25,30,35,40
QUICK_PEER_LAGS=1,2,3,4
TAILS=(0.2 0.25 0.3 0.35)   # validation tails of the sensitivity table; 0.3 is the headline
DATASETS=(
"cascaded_tanks|$D/cascaded_tanks/train.csv.gz|test_w50=$D/cascaded_tanks/test.csv.gz:50;test_w5=$D/cascaded_tanks/test.csv.gz:5|V|1|1|$PEER_LAGS|$PEER_LAGS|2,3|$PEER_TERMS|--n 1..4 --p 0..4 --nk 0..1 --kappa 1,1,0"
"emps|$D/emps/train.csv.gz|test=$D/emps/test.csv.gz:20|mm|1000|2|$PEER_LAGS|$PEER_LAGS|2,3|$PEER_TERMS|--n 1..4 --p 0..6 --nk 0..1 --kappa 1,1,0"
"silverbox|$D/silverbox/train.csv.gz|multisine=$D/silverbox/test_multisine.csv.gz:50;arrow_full=$D/silverbox/test_arrow.csv.gz:50;arrow_no_extrapolation=$SB_ARROW32:50|mV|1000|0|$PEER_LAGS|$PEER_LAGS|2,3|$PEER_TERMS|--n 1..6 --p 0..6 --nk 0..1 --kappa 1,1,0"
"wiener_hammerstein|$D/wiener_hammerstein/train.csv.gz|test=$D/wiener_hammerstein/test.csv.gz:50|mV|1000|0|$PEER_LAGS|$PEER_LAGS|2,3|$PEER_TERMS|--n 1..6 --p 0..6 --nk 0..1 --kappa 1,1,0"
)
# Grid of extra settings per set (';'-separated, appended to the base range; "-" = the base alone):
# intercept off/on (validation decides whether a record is centred enough: Silverbox, nominally
# zero-mean, has an output offset and wins with it) x {linear ARX-affine, '--inputs y' = polynomial
# NARX in y of degree smax 2, 3, 4, affine in u}. Without --inputs smax has no effect, so it is not
# gridded there. 8 fits per set; kappa weights 1,1,0 (accuracy-driven; unstable candidates never win).
MM_GRID_DEFAULT="-;--inputs y --smax 2;--inputs y --smax 3;--inputs y --smax 4;--intercept;--intercept --inputs y --smax 2;--intercept --inputs y --smax 3;--intercept --inputs y --smax 4"
# Plus greedy term selection (--search greedy, Remark 2), which affords higher degrees, and for
# Wiener-Hammerstein delayed input copies u@1,u@2 (products across lags) with narrower orders
# (a later --n/--p/--nk overrides the base range), since greedy costs steps x dictionary size.
MM_GREEDY="--intercept --inputs y --smax 4 --search greedy;--intercept --inputs y --smax 5 --search greedy;--intercept --inputs y --smax 6 --search greedy"
declare -A MM_GRID=(
  [cascaded_tanks]="$MM_GRID_DEFAULT;$MM_GREEDY"
  [emps]="$MM_GRID_DEFAULT"
  [silverbox]="$MM_GRID_DEFAULT"
  [wiener_hammerstein]="$MM_GRID_DEFAULT;--intercept --inputs u@1,u@2,y --smax 3 --n 1..4 --p 0..3 --nk 1 --search greedy"
)
# Multiple-model stage (mmnarx fit --schedule y --zones ...), run after the single model of each real set.
# Scheduled on the output y (the natural scheduling variable of these SISO records). Settings grid =
# MULTI_DICT (dictionary) x MULTI_MODES (zones, buffer, local fit, per-mode criterion), each appended
# to MULTI_BASE. Choice rule: the smallest MULTI_SCORE of the fit JSON -- 'cv_J' (rolling-origin
# free-run validation, --cv 3: 3 held-out windows after the first half of the training record, each
# simulated by a model fitted on the rows before it) on the short Cascaded Tanks record, the fit's
# mixed free-run validation 'J' (last 30 %) on the long records; ties: the earlier setting. Only the
# winner is simulated on the test set(s).
# Cascaded Tanks reproduces tests/cascaded_tanks.rs (multiple_model_chosen_by_rolling_origin_validation):
# nk = 1, intercept, {linear, y in d with smax 2, 3} x zones {auto:2, auto:3, 4|6, 3.5|5|6.5, 9
# (overflow, y >= 9 V)} x buffer {default, 1.0} x {hard, weighted} x {simulation, prediction}: 120 fits.
# Long records (EMPS 25k, Silverbox 87k, Wiener-Hammerstein 100k rows): the single-model dictionary
# grid x {auto:2, auto:3}, weighted fits, default buffers: 16 fits of 1-4 s each.
MULTI_LONG_MODES="--schedule y --zones auto:2 --local weighted;--schedule y --zones auto:3 --local weighted"
declare -A MULTI_BASE=(
  [cascaded_tanks]="--n 1..4 --p 0..4 --kappa 1,1,0 --intercept --cv 3"
  [emps]="--n 1..4 --p 0..6 --nk 0..1 --kappa 1,1,0"
  [silverbox]="--n 1..6 --p 0..6 --nk 0..1 --kappa 1,1,0"
  [wiener_hammerstein]="--n 1..6 --p 0..6 --nk 0..1 --kappa 1,1,0"
)
declare -A MULTI_DICT=(
  [cascaded_tanks]="-;--inputs y --smax 2;--inputs y --smax 3"
  [emps]="$MM_GRID_DEFAULT"
  [silverbox]="$MM_GRID_DEFAULT"
  [wiener_hammerstein]="$MM_GRID_DEFAULT"
)
tanks_modes=""
for z in auto:2 auto:3 4,6 3.5,5,6.5 9; do
  for b in "" "--buffer 1.0"; do
    for l in hard weighted; do
      for e in simulation prediction; do
        tanks_modes+="${tanks_modes:+;}--schedule y --zones $z${b:+ $b} --local $l --error $e"
      done
    done
  done
done
declare -A MULTI_MODES=(
  [cascaded_tanks]="$tanks_modes"
  [emps]="$MULTI_LONG_MODES"
  [silverbox]="$MULTI_LONG_MODES"
  [wiener_hammerstein]="$MULTI_LONG_MODES"
)
declare -A MULTI_SCORE=([cascaded_tanks]=cv_J [emps]=J [silverbox]=J [wiener_hammerstein]=J)
# Output-error stage (mmnarx fit --output-error: the parameters refined by Levenberg-Marquardt on the
# free-run error), run after the least-squares stages of each real set. No new structure choice:
# both fits start from the winning single-model setting of MM_GRID (its options as recorded in
# mmnarx_<set>.grid.json, chosen there by validation J).
#  * single model (mmnarx_oe_<set>): that command line plus --output-error; one fit, no choice.
#  * multiple model (mmnarx_oe_multi_<set>): that command line plus --output-error --schedule y and
#    one setting of OE_MODES (zones, buffer, shrinkage mu of the modes toward the global model);
#    choice rule: smallest validation J of the fit JSON (free run on the last 30 % of the training
#    record); ties: the earlier setting. Only the winner is simulated on the test set(s).
# Cascaded Tanks: exactly the grid of tests/cascaded_tanks.rs (output_error_grid), in its order:
# zones {6, 8, 9, 5|8, 4|6|8} x buffer {0.5, 1} x mu {0.001, 0.01, 0.1} (30 fits, ~0.07 s each).
# Long records: zones auto:2, auto:3 (default buffer) x mu {0.001, 0.01, 0.1}. A refinement
# iteration costs one free run plus the exact sensitivity pass and the normal equations, so most
# of a long record's fit time is its least-squares structure search: Silverbox (87k rows) ~4 s
# single, ~5 s per multiple-model fit; Wiener-Hammerstein (100k rows, greedy search ~36 s) ~42 s
# single, ~45 s per multiple-model fit, so it keeps auto:2 only (3 fits, ~2.5 min).
# An empty OE_MODES entry = output-error single model only.
OE_MU="0.001 0.01 0.1"
oe_grid() {  # "Z1;Z2" "B1;B2" -> zones x buffer x mu settings, ';'-separated ('-' = default buffer)
    local out="" z b m zs=() bs=()
    IFS=';' read -r -a zs <<< "$1"; IFS=';' read -r -a bs <<< "$2"
    for z in "${zs[@]}"; do
        for b in "${bs[@]}"; do
            [[ $b == "-" ]] && b=""
            for m in $OE_MU; do
                out+="${out:+;}--zones $z${b:+ --buffer $b} --shrink $m"
            done
        done
    done
    echo "$out"
}
declare -A OE_MODES=(
  [cascaded_tanks]="$(oe_grid "6;8;9;5,8;4,6,8" "0.5;1")"
  [emps]="$(oe_grid "auto:2;auto:3" "-")"
  [silverbox]="$(oe_grid "auto:2;auto:3" "-")"
  [wiener_hammerstein]="$(oe_grid "auto:2" "-")"
)
# Timing block: the final fit of each tool's chosen setting, alternated, TIME_REPEATS times on
# records up to TIME_SHORT_ROWS rows, TIME_REPEATS_LONG times on longer ones (medians reported).
TIME_REPEATS=5; TIME_REPEATS_LONG=3; TIME_SHORT_ROWS=5000
SYNTH_N_ALL=(1000 10000 100000 1000000)
SYNTH_W=10
SYNTH_PEER_GRID=(--ylags 1,2,3 --xlags 1,2 --degrees 2 --term-counts 2,3,4,5,6,8,10)
SYNTH_MM_OPTS="--n 1..3 --p 0..2 --nk 0..1 --smax 2 --kappa 1,1,0"
SYNTH_MM_GRID="-"   # one setting: the search range above is already the settings search
# How mmnarx is told about the second measured signal x of the synthetic records: x enters the
# polynomial input terms (u stays affine), checked against 'mmnarx fit --help'.
SYNTH_MM_SIGNAL_OPT="--inputs"
# ---------------------------------------------------------------------------------------------

echo "$*" > "$res/args.txt"
# machine.txt describes this run; machine_peer.txt the run that measured the peer results in $res
# (kept as it is by --mmnarx-only, which reuses them)
[[ $run_peer == 0 && ! -f $res/machine_peer.txt && -f $res/machine.txt ]] && cp "$res/machine.txt" "$res/machine_peer.txt"
{ echo "date: $(date -u +%Y-%m-%dT%H:%M:%SZ)"; echo "nproc: $(nproc)";
  echo "cpu: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | sed 's/^ *//')";
  echo "mem: $(free -h | awk '/Mem:/{print $2}')"; echo "kernel: $(uname -r)";
  echo "git: $(git rev-parse --short HEAD 2>/dev/null || echo unknown)"; echo "quick: $quick";
  echo "load_start: $(cut -d' ' -f1-3 /proc/loadavg)"; } > "$res/machine.txt"
run_t0=$(date +%s)
[[ $run_peer == 1 ]] && cp "$res/machine.txt" "$res/machine_peer.txt"

# GNU time for mmnarx's wall time and peak RSS
gtime=""
if /usr/bin/time -f '%e %M' true >/dev/null 2>&1; then
    gtime=/usr/bin/time
elif [[ $(id -u) == 0 ]] && command -v apt-get >/dev/null; then
    log "installing Debian's 'time' package for /usr/bin/time"
    (apt-get install -y -qq time >/dev/null 2>&1 || { apt-get update -qq >/dev/null && apt-get install -y -qq time >/dev/null; }) \
        && gtime=/usr/bin/time || log "could not install GNU time: mmnarx peak memory will be missing"
else
    log "GNU time missing and not root: mmnarx peak memory will be missing"
fi

# mmnarx build and capability check. The binary lives in cargo's target directory, which honours
# CARGO_TARGET_DIR (and .cargo/config): ask cargo metadata rather than assuming ./target.
mm=""
mm_ok=0
if [[ $run_mm == 1 ]]; then
    if ! command -v cargo >/dev/null; then
        log "cargo not found: skipping mmnarx"
    else
        log "building mmnarx (cargo build --release, target dir ${CARGO_TARGET_DIR:-from cargo metadata})"
        if nice -n 10 cargo build --release --quiet 2> "$work/cargo-build.log"; then
            tdir="$(cargo metadata --format-version 1 --no-deps 2>/dev/null \
                    | python3 -c 'import json,sys; print(json.load(sys.stdin)["target_directory"])' 2>/dev/null || true)"
            [[ -n $tdir ]] || tdir="${CARGO_TARGET_DIR:-$root/target}"
            mm="$tdir/release/mmnarx"
            log "mmnarx binary: $mm"
            # the skeleton binary accepted any arguments silently: require the documented options
            # (help captured first: 'grep -q' closing the pipe early would fail the pipeline under pipefail)
            fit_help="$("$mm" fit --help 2>&1 || true)"; sim_help="$("$mm" simulate --help 2>&1 || true)"
            if [[ -x $mm ]] && grep -q -- "--data" <<< "$fit_help" && grep -q -- "--skip" <<< "$sim_help"; then
                mm_ok=1
            else
                log "mmnarx at $mm has no 'fit'/'simulate' command: skipping the mmnarx half (peer half still runs)"
            fi
        else
            log "cargo build --release failed (see $work/cargo-build.log): skipping mmnarx"
        fi
    fi
fi
# never report a stale result
if [[ $run_mm == 1 ]]; then rm -f "$res"/mmnarx_* "$res"/timing_*; fi
if [[ $run_peer == 1 ]]; then rm -f "$res"/sysidentpy_* "$res"/n4sid_* "$res"/timing_*; fi
echo "$mm_ok" > "$res/mmnarx_available.txt"

PY=""
if [[ $run_peer == 1 ]]; then
    PY="$(bash bench/peers/setup.sh)"
fi
PYR="${PY:-python3}"   # synthetic.py needs numpy; report.py is standard library only
if ! "$PYR" -c 'import numpy' 2>/dev/null; then
    # --mmnarx-only on a fresh checkout: the synthetic records still need numpy, from the peer venv
    PYR="$(bash bench/peers/setup.sh)"
fi

# derived test file: Silverbox arrow without extrapolation = first 32000 rows of test_arrow
if [[ ! -s "$SB_ARROW32" ]]; then
    { zcat "$D/silverbox/test_arrow.csv.gz" | head -n 32001 | gzip -9 -n > "$SB_ARROW32.tmp"; } || true
    mv "$SB_ARROW32.tmp" "$SB_ARROW32"
fi
[[ $(zcat "$SB_ARROW32" | wc -l) == 32001 ]] || { echo "run.sh: error: $SB_ARROW32 does not have 32000 data rows" >&2; exit 1; }

# ---------------------------------------------------------------------------------------------
mm_fit_one() {  # out train opts -> out.{fit.stdout,fit.stderr,fit.time,fit.json}, model out.model.json
    local out="$1" train="$2" opts="$3"
    # the validation tail VF (default 0.3); --auto has its own protocol and refuses the option
    local vf_opt="--validation-fraction ${VF:-0.3}"
    # every grid row states its switches: the paper's fit (no constant term, least squares)
    # unless the row says --intercept or --output-error, which override (the later flag wins)
    local paper="--no-intercept --least-squares"
    [[ " $opts " == *" --auto "* ]] && vf_opt="" && paper=""
    local t0; t0=$(date +%s.%N)
    # The timed process is the whole `mmnarx fit` (CSV read, search, refit, model write).
    # shellcheck disable=SC2086
    if [[ -n $gtime ]]; then
        # GNU time gives the peak RSS (%M); its %e has 10 ms resolution, too coarse for a 1 ms fit, so the
        # wall time written is date's nanosecond clock around the same process (adds ~1 ms for time's fork).
        nice -n 10 $gtime -f '%e %M' -o "$out.fit.gtime" "$mm" fit --data "$train" --y y --u u $paper $opts $vf_opt \
            --out "$out.model.json" --json > "$out.fit.stdout" 2> "$out.fit.stderr" || return 1
        awk -v a="$t0" -v b="$(date +%s.%N)" -v m="$(awk '{print $2}' "$out.fit.gtime")" 'BEGIN{printf "%.4f %s\n", b-a, m}' > "$out.fit.time"
    else
        nice -n 10 "$mm" fit --data "$train" --y y --u u $paper $opts $vf_opt --out "$out.model.json" --json \
            > "$out.fit.stdout" 2> "$out.fit.stderr" || return 1
        awk -v a="$t0" -v b="$(date +%s.%N)" 'BEGIN{printf "%.2f NA\n", b-a}' > "$out.fit.time"
    fi
    tail -n 1 "$out.fit.stdout" > "$out.fit.json"
    grep -q '"J"' "$out.fit.json" || return 1
}

cross() {  # "a;b" "c;d" -> "a c;a d;b c;b d" ('-' = empty)
    local out="" x y xs=() ys=()
    IFS=';' read -r -a xs <<< "$1"; IFS=';' read -r -a ys <<< "$2"
    for x in "${xs[@]}"; do
        [[ $x == "-" ]] && x=""
        for y in "${ys[@]}"; do
            [[ $y == "-" ]] && y=""
            local z="$x${x:+${y:+ }}$y"
            out+="${out:+;}${z:--}"
        done
    done
    echo "$out"
}

chosen_options() {  # grid.json -> the fit options of its chosen setting (fails if none was chosen)
    python3 - "$1" <<'PYEOF'
import json, sys
try:
    g = json.load(open(sys.argv[1]))
except (OSError, ValueError):
    sys.exit(1)
opts = [r["options"] for r in g.get("settings", []) if r["index"] == g.get("chosen")]
if not opts:
    sys.exit(1)
print(opts[0])
PYEOF
}

run_mmnarx() {  # name train tests base-options grid(';'-separated, '-' = base alone) [score key, default J]
    local name="$1" train="$2" tests="$3" base="$4" grid="$5" key="${6:-J}"
    local out="$res/mmnarx_$name" gdir="$work/mmnarx_$name.grid"
    rm -rf "$gdir"; mkdir -p "$gdir"
    local settings=() i=0
    IFS=';' read -r -a settings <<< "$grid"
    : > "$gdir/index.tsv"; : > "$gdir/failed.tsv"
    for st in "${settings[@]}"; do
        [[ $st == "-" ]] && st=""
        local opts="$base${st:+ $st}"
        log "mmnarx fit $name [$i] $opts"
        if mm_fit_one "$gdir/$i" "$train" "$opts"; then
            printf '%s\t%s\n' "$i" "$opts" >> "$gdir/index.tsv"
        else
            log "mmnarx fit $name [$i] FAILED: $(tail -n 1 "$gdir/$i.fit.stderr")"
            printf '%s\t%s\t%s\n' "$i" "$opts" "$(tail -n 1 "$gdir/$i.fit.stderr" | tr '\t' ' ')" >> "$gdir/failed.tsv"
        fi
        i=$((i + 1))
    done
    # choice rule: smallest validation J among the fitted settings; ties keep the earlier one.
    # Writes out.grid.json (every setting, its J, winner, time, memory) and prints the winner's index.
    local win
    win="$(python3 - "$gdir" "$out.grid.json" "$key" <<'PYEOF'
import json, math, os, sys
gdir, dst, key = sys.argv[1], sys.argv[2], sys.argv[3]
def fin(v):
    return float(v) if v is not None and math.isfinite(float(v)) else None
rows = []
for line in open(os.path.join(gdir, "index.tsv")):
    i, opts = line.rstrip("\n").split("\t", 1)
    d = json.loads(open(os.path.join(gdir, f"{i}.fit.json")).read())
    wall, kib = open(os.path.join(gdir, f"{i}.fit.time")).read().split()[:2]
    score = fin(d.get(key))
    row = {"index": int(i), "options": opts, "J": fin(d.get("J")), "score": math.inf if score is None else score,
           "n": d.get("n"), "p": d.get("p"), "nk": d.get("nk"),
           "l": d.get("l"), "terms": len(d.get("terms") or []), "candidates": d.get("candidates"),
           "wall_seconds": float(wall), "peak_rss_kib": None if kib == "NA" else int(kib)}
    if "modes" in d:  # multiple model: zones, rolling-origin score, per-mode structure
        row.update({"cv_J": fin(d.get("cv_J")), "e_m": fin(d.get("e_m")), "zones": d.get("zones"),
                    "buffers": d.get("buffers"),
                    "modes": [{k: m.get(k) for k in ("range", "n", "p", "nk", "l", "J", "samples")}
                              for m in d["modes"]]})
    rows.append(row)
failed = []
for line in open(os.path.join(gdir, "failed.tsv")):
    i, opts, why = (line.rstrip("\n").split("\t", 2) + [""])[:3]
    failed.append({"index": int(i), "options": opts, "reason": why})
best = min(rows, key=lambda r: (r["score"], r["index"])) if rows else None
if best is not None and not math.isfinite(best["score"]):
    best = None
rule = {"J": "smallest validation J (free-run, the validation tail of the training record); ties: earlier setting",
        "cv_J": "smallest rolling-origin J_cv (free-run, 3 held-out windows after the first half of the "
                "training record, each by a model fitted on the rows before it); ties: earlier setting"}[key]
out = {"rule": rule, "score_key": key,
       "settings": [{**r, "score": (r["score"] if math.isfinite(r["score"]) else None)} for r in rows],
       "failed": failed,
       "chosen": None if best is None else best["index"],
       "grid_wall_seconds": sum(r["wall_seconds"] for r in rows),
       "grid_peak_rss_kib": max((r["peak_rss_kib"] or 0) for r in rows) if rows else None}
json.dump(out, open(dst, "w"), indent=1)
print("" if best is None else best["index"])
PYEOF
)" || win=""
    if [[ -z $win ]]; then log "mmnarx $name: no setting fitted with a finite validation J"; return 0; fi
    log "mmnarx $name: chosen setting [$win] $(awk -F'\t' -v w="$win" '$1==w{print $2}' "$gdir/index.tsv")"
    for ext in fit.stdout fit.stderr fit.time fit.json; do cp "$gdir/$win.$ext" "$out.$ext"; done
    local model="$work/mmnarx_$name.model.json"
    cp "$gdir/$win.model.json" "$model"
    local IFS=';'
    for spec in $tests; do
        local tname="${spec%%=*}" rest="${spec#*=}"
        local file="${rest%%:*}" w="${rest#*:}"
        w="${w%%:*}"
        "$mm" simulate --model "$model" --data "$file" --skip "$w" --json > "$out.$tname.sim.stdout" 2> "$out.$tname.sim.stderr" \
            || { log "mmnarx simulate $name/$tname FAILED: $(tail -n 1 "$out.$tname.sim.stderr")"
                 # a free run that diverged on the test set is a result (reported as such), not a gap
                 if grep -q "not finite" "$out.$tname.sim.stderr"; then
                     python3 -c 'import json,sys; print(json.dumps({"rmse": None, "diverged": True, "reason": sys.argv[1]}))' \
                         "$(tail -n 1 "$out.$tname.sim.stderr")" > "$out.$tname.sim.json"
                 fi
                 continue; }
        tail -n 1 "$out.$tname.sim.stdout" > "$out.$tname.sim.json"
        grep -q '"rmse"' "$out.$tname.sim.json" || { log "mmnarx simulate $name/$tname printed no result JSON"; rm -f "$out.$tname.sim.json"; }
    done
}

run_peer_set() {  # name train tests unit scale ylags xlags degrees terms [extra args...]
    local name="$1" train="$2" tests="$3" unit="$4" scale="$5" yl="$6" xl="$7" deg="$8" tc="$9"; shift 9
    local targs=() IFS=';'
    for spec in $tests; do targs+=(--test "$spec"); done
    unset IFS
    log "sysidentpy $name (grid ylags=$yl xlags=$xl degrees=$deg; $*)"
    nice -n 10 "$PY" bench/peers/sysidentpy_peer.py run --name "$name" --train "$train" "${targs[@]}" \
        --ylags "$yl" --xlags "$xl" --degrees "$deg" --term-counts "$tc" --max-terms "${tc##*,}" \
        --threads 1 --unit "$unit" --unit-scale "$scale" "$@" \
        --out "$res/sysidentpy_$name.json" > /dev/null 2> "$work/sysidentpy_$name.log" \
        || { log "sysidentpy $name FAILED (see $work/sysidentpy_$name.log)"; tail -n 5 "$work/sysidentpy_$name.log" >&2; return 0; }
}

run_n4sid_set() {  # name train tests unit scale [extra args...]
    local name="$1" train="$2" tests="$3" unit="$4" scale="$5"; shift 5
    local targs=() IFS=';'
    for spec in $tests; do targs+=(--test "$spec"); done
    unset IFS
    log "n4sid $name ($*)"
    nice -n 10 "$PY" bench/peers/n4sid_peer.py --name "$name" --train "$train" "${targs[@]}" \
        --unit "$unit" --unit-scale "$scale" "$@" --out "$res/n4sid_$name.json" 2> "$work/n4sid_$name.log" \
        || { log "n4sid $name FAILED (see $work/n4sid_$name.log)"; tail -n 5 "$work/n4sid_$name.log" >&2; return 0; }
}

variant_opts() {  # options variant -> the options with --nk replaced: uk 0..1 (u(k) read), nouk 1
    local o
    o="$(sed -E 's/ ?--nk [^ ]+//g' <<< "$1")"
    if [[ $2 == uk ]]; then echo "$o --nk 0..1"; else echo "$o --nk 1"; fi
}

time_block() {  # name train: the chosen final fits of mmnarx and SysIdentPy, alternated -> timing_<name>.json
    local name="$1" train="$2" opts="" ps="" reps=$TIME_REPEATS r t
    opts="$(chosen_options "$res/mmnarx_$name.grid.json" 2>/dev/null)" || opts=""
    ps="$(python3 -c 'import json,sys; print(json.dumps(json.load(open(sys.argv[1]))["chosen"]))' \
          "$res/sysidentpy_$name.json" 2>/dev/null)" || ps=""
    [[ -n $opts && -n $ps ]] || { log "timing $name: a chosen setting is missing, skipped"; return 0; }
    (( $(zcat -f "$train" | wc -l) > TIME_SHORT_ROWS )) && reps=$TIME_REPEATS_LONG
    local tdir="$work/timing_$name"; rm -rf "$tdir"; mkdir -p "$tdir"
    log "timing $name: $reps rounds of mmnarx / SysIdentPy 1 thread / SysIdentPy 2 threads"
    local peer_extra=()
    [[ $name == *.uk ]] && peer_extra=(--input-now)
    for ((r = 0; r < reps; r++)); do
        mm_fit_one "$tdir/mm$r" "$train" "$opts" || log "timing $name: mmnarx fit failed"
        for t in 1 2; do
            nice -n 10 "$PY" bench/peers/sysidentpy_peer.py time --train "$train" --settings "$ps" --threads "$t" \
                "${peer_extra[@]}" > "$tdir/peer$t.$r.json" 2>> "$tdir/peer.log" || log "timing $name: peer fit failed"
        done
    done
    python3 - "$tdir" "$reps" "$res/timing_$name.json" <<'PYEOF'
import json, os, statistics, sys
tdir, reps, dst = sys.argv[1], int(sys.argv[2]), sys.argv[3]
def get(path, key):
    try:
        return float(json.loads(open(path).read().strip().splitlines()[-1])[key])
    except (OSError, ValueError, KeyError, IndexError):
        return None
def wall(path):
    try:
        return float(open(path).read().split()[0])
    except (OSError, ValueError, IndexError):
        return None
runs = {"mmnarx_in_process": [get(f"{tdir}/mm{r}.fit.json", "seconds") for r in range(reps)],
        "mmnarx_process_wall": [wall(f"{tdir}/mm{r}.fit.time") for r in range(reps)],
        "sysidentpy_threads1": [get(f"{tdir}/peer1.{r}.json", "fit_seconds") for r in range(reps)],
        "sysidentpy_threads2": [get(f"{tdir}/peer2.{r}.json", "fit_seconds") for r in range(reps)]}
med = {k: (statistics.median([x for x in v if x is not None]) if any(x is not None for x in v) else None)
       for k, v in runs.items()}
json.dump({"repeats": reps, "order": "per round: mmnarx fit, SysIdentPy 1 thread, SysIdentPy 2 threads",
           "runs": runs, "median": med}, open(dst, "w"), indent=1)
PYEOF
}

for row in "${DATASETS[@]}"; do
    IFS='|' read -r name train tests unit scale inquick yl xl deg tc mmopts <<< "$row"
    [[ $quick == 1 && $inquick == 0 ]] && continue
    light=0
    if [[ $quick == 1 && $inquick == 2 ]]; then light=1; yl=$QUICK_PEER_LAGS; xl=$QUICK_PEER_LAGS; fi
    for v in nouk uk; do
        nm="$name.$v"
        peer_u=(); n4_u=()
        if [[ $v == uk ]]; then peer_u=(--input-now); else n4_u=(--delay-input); fi
        tails=("${TAILS[@]}")
        [[ $light == 1 && $v == uk ]] && tails=(0.3)   # --quick: the flagged closed-loop row on the headline tail only
        tails_csv="$(IFS=,; echo "${tails[*]}")"
        [[ $run_peer == 1 ]] && run_peer_set "$nm" "$train" "$tests" "$unit" "$scale" "$yl" "$xl" "$deg" "$tc" \
            --validation-fractions "$tails_csv" "${peer_u[@]}"
        [[ $mm_ok == 1 ]] && run_mmnarx "$nm" "$train" "$tests" "$(variant_opts "$mmopts" "$v")" "${MM_GRID[$name]:--}"
        [[ $run_peer == 1 ]] && run_n4sid_set "$nm" "$train" "$tests" "$unit" "$scale" \
            --validation-fractions "$tails_csv" "${n4_u[@]}"
        if [[ $mm_ok == 1 && $light == 0 && -n ${MULTI_BASE[$name]:-} ]]; then
            if grep -q -- "--schedule" <<< "$fit_help"; then
                run_mmnarx "multi_$nm" "$train" "$tests" "$(variant_opts "${MULTI_BASE[$name]}" "$v")" \
                    "$(cross "${MULTI_DICT[$name]}" "${MULTI_MODES[$name]}")" "${MULTI_SCORE[$name]}"
            else
                log "mmnarx fit has no --schedule: skipping the multiple-model stage"
            fi
        fi
        if [[ $mm_ok == 1 && -v OE_MODES[$name] ]]; then
            if ! grep -q -- "--output-error" <<< "$fit_help"; then
                log "mmnarx fit has no --output-error: skipping the output-error stage"
            elif ! winner="$(chosen_options "$res/mmnarx_$nm.grid.json")"; then
                log "mmnarx $nm: no single-model winner: skipping the output-error stage"
            else
                run_mmnarx "oe_$nm" "$train" "$tests" "$winner --output-error" "-"
                if [[ -n ${OE_MODES[$name]} && $light == 0 ]]; then
                    run_mmnarx "oe_multi_$nm" "$train" "$tests" "$winner --output-error --schedule y" "${OE_MODES[$name]}" J
                fi
            fi
        fi
        if [[ $mm_ok == 1 && $light == 0 ]] && grep -q -- "--auto" <<< "$fit_help"; then
            # --auto's own range (docs/auto.md: --nk 0..3); without u(k) its delays from 1
            if [[ $v == uk ]]; then run_mmnarx "auto_$nm" "$train" "$tests" "--auto" "-"
            else run_mmnarx "auto_$nm" "$train" "$tests" "--auto --nk 1..3" "-"; fi
        fi
        if [[ $mm_ok == 1 ]]; then
            for f in "${tails[@]}"; do
                [[ $f == 0.3 ]] && continue   # the headline grid above
                VF=$f run_mmnarx "$nm.vf$f" "$train" "$tests" "$(variant_opts "$mmopts" "$v")" "${MM_GRID[$name]:--}"
            done
        fi
        [[ $mm_ok == 1 && $run_peer == 1 ]] && time_block "$nm" "$train"
    done
done

# synthetic records
ns=()
[[ $quick == 1 ]] || ns=("${SYNTH_N_ALL[@]}")
if (( ${#ns[@]} )); then
    synth=target/bench-synth
    log "synthetic records N = ${ns[*]} in $synth"
    "$PYR" bench/synthetic.py --out-dir "$synth" --n "$(IFS=,; echo "${ns[*]}")"
    mm_synth_sig=""
    if [[ $mm_ok == 1 ]]; then
        if grep -q -- "$SYNTH_MM_SIGNAL_OPT" <<< "$fit_help"; then
            mm_synth_sig="$SYNTH_MM_SIGNAL_OPT x"
        else
            log "mmnarx fit has no '$SYNTH_MM_SIGNAL_OPT' option for the second signal x: skipping mmnarx on synthetic records"
        fi
    fi
    for n in "${ns[@]}"; do
        [[ $run_peer == 1 ]] && run_peer_set "synth_$n" "$synth/$n.csv" "test=$synth/test.csv:$SYNTH_W" "" 1 \
            "$(echo "${SYNTH_PEER_GRID[1]}")" "${SYNTH_PEER_GRID[3]}" "${SYNTH_PEER_GRID[5]}" "${SYNTH_PEER_GRID[7]}" --u u --u x
        if [[ $mm_ok == 1 && -n $mm_synth_sig ]]; then
            run_mmnarx "synth_$n" "$synth/$n.csv" "test=$synth/test.csv:$SYNTH_W" "$SYNTH_MM_OPTS $mm_synth_sig" "$SYNTH_MM_GRID"
        fi
    done
fi

{ echo "load_end: $(cut -d' ' -f1-3 /proc/loadavg)"; echo "wall: $(( ($(date +%s) - run_t0) / 60 )) min $(( ($(date +%s) - run_t0) % 60 )) s"; } >> "$res/machine.txt"
log "writing $report_out"
python3 bench/report.py --results "$res" --out "$report_out" --anchors bench/anchors.json
log "done: $report_out, raw JSON in $res/"
