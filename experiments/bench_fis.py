"""SocialFIS evaluations per second (batched, CPU) beside pyfuzzylite's vectorised engine,
scikit-fuzzy's ControlSystemSimulation and torch-fis's batched MamdaniSystem, at the same centroid
resolution (1000).

What it measures: crisp lateral-spread evaluations per second of the ``thesis-initial``
:class:`torchprox.SocialFIS` (Table 3.1, min/max Mamdani, centroid on 1000 midpoints) through its
three centroid routes, ``"sorted"`` (default, eager), ``"dense"`` (eager, materialises a
batch x 4 x 1000 aggregate) and ``"compiled"`` (torch.compile of the dense route; its compile
time is reported on its own line), beside

* pyfuzzylite 8 (``fuzzylite``): the same FIS exported with ``export_model(fis, "....fll")`` and
  evaluated by ``Engine.process()`` on numpy arrays (its vectorised mode), and
* scikit-fuzzy 0.5 (``skfuzzy.control``): the same system rebuilt from ``fis.spec()``, one
  ``ControlSystemSimulation.compute()`` per sample (its only mode), and
* torch-fis 0.2 (PyPI ``torch-fis``, imported as ``fuzzy_torch``; the other differentiable
  Mamdani library on PyPI): the same system rebuilt from ``fis.spec()`` as a
  ``fuzzy_torch.MamdaniSystem`` (``SigmoidMF``/``GaussianMF``, min AND, min implication, max
  aggregation, ``Centroid``), evaluated batched on the same float32 tensors, in eval mode (so it
  caches its output sets) under ``torch.inference_mode()``. Its ``Centroid(lo, hi, J)`` samples
  ``torch.linspace(lo, hi, J)`` (the end points); ``Centroid(lo + dx/2, hi - dx/2, J)`` with
  ``dx = (hi - lo) / J`` gives our J midpoints (to float32 rounding), so that is what is built;
  the disagreement of its stock end-point grid is printed for information. It is checked against
  torchprox on 5,000 separately seeded samples before it is timed, and optional: without it the
  row is skipped with the reason (``pip install --no-deps torch-fis==0.2.0``).

Inputs are seeded: gender ~ U[0, 1], distance ~ U[0, 8] m, relationship ~ U[0, 1], float32.
Each engine is warmed up once at its timed size, then timed ``--repeats`` times with
``time.perf_counter``; the table gives the best (min) time's rate and the median's. Both
reference engines are also checked against torchprox on the samples they evaluated.
torch runs with ``torch.set_num_threads(2)`` (the 2-core machine this was written for).

Targets: torchprox >= 1,000,000 FIS evaluations/s and >= 100x pyfuzzylite (judged on the best
time), PASS/FAIL for each of the sorted and compiled routes.

Run from the repository root:

    .venv/bin/python experiments/bench_fis.py            # full run (~50 s on 2 quiet cores)
    .venv/bin/python experiments/bench_fis.py --quick    # smaller batches, fewer repeats
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
import tempfile
import time

import numpy as np
import torch
from _timing import timed  # experiments/_timing.py (scripts run from anywhere: sys.path[0] is this folder)

import torchprox as tp

THREADS = 2
RESOLUTION = 1000
TARGET_RATE = 1_000_000
TARGET_VS_FUZZYLITE = 100.0
TORCHFIS_CHECK_N = 5_000  # samples of torch-fis's correctness check, made before it is timed


def make_inputs(n: int, seed: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    gender = torch.rand(n, generator=g, dtype=torch.float32)
    distance = torch.rand(n, generator=g, dtype=torch.float32) * 8.0
    relationship = torch.rand(n, generator=g, dtype=torch.float32)
    return gender, distance, relationship


def fuzzylite_engine(fis: tp.SocialFIS, tmpdir: str):
    import fuzzylite as fl

    path = os.path.join(tmpdir, "social.fll")
    tp.export_model(fis, path)
    return fl.FllImporter().from_file(path), fl.__version__


def skfuzzy_simulation(fis: tp.SocialFIS):
    import skfuzzy as fuzz
    from skfuzzy import control as ctrl

    from torchprox.export import to_skfuzzy

    # cache=False: every sample is new anyway; the cache would only grow
    sim = ctrl.ControlSystemSimulation(to_skfuzzy(fis, input_step=1e-3), cache=False)
    return sim, fis.input_names, fis.output_variable.name, fuzz.__version__


def torchfis_system(fis: tp.SocialFIS, midpoints: bool = True):
    """``fis.spec()`` as a torch-fis ``MamdaniSystem`` (eval mode) and torch-fis's version.

    ``midpoints=False``: torch-fis's stock ``Centroid(lo, hi, J)``, sampled at ``linspace(lo, hi, J)``.
    Raises ImportError when torch-fis is not installed.
    """
    import fuzzy_torch as ft

    def mf(s: dict):
        if s["type"] == "sigmoid":  # both: sigmoid(slope * (x - center))
            return ft.SigmoidMF(s["slope"], s["center"])
        if s["type"] == "gaussian":  # both: exp(-(x - mean)^2 / (2 sd^2))
            return ft.GaussianMF(s["mean"], s["sd"])
        raise ValueError(f"torch-fis peer: no counterpart for membership function {s['type']!r}")

    def variable(v: dict):
        lo, hi = v["range"]  # torch-fis reads an input's range only for plots and TSK
        var = ft.FuzzyVariable(v["name"], lo, math.inf if hi is None else hi)
        for term, s in v["terms"].items():
            var.add_term(term, mf(s))
        return var

    spec = fis.spec()
    inputs = [variable(v) for v in spec["inputs"]]
    out = variable(spec["output"])
    rules = [ft.FuzzyRule(list(zip(inputs, r["if"], strict=True)), (out, r["then"]), t_norm=ft.Min())
             for r in spec["rules"]]
    (lo, hi), j = spec["output"]["range"], spec["resolution"]
    half = (hi - lo) / j / 2 if midpoints else 0.0
    system = ft.MamdaniSystem(inputs, out, rules, defuzz_method=ft.Centroid(lo + half, hi - half, j),
                              implication=ft.Min(), aggregation=ft.Max(), no_rule_value=spec["default"])
    return system.eval(), ft.__version__


def rate(n: int, times: list[float]) -> tuple[float, float]:
    """(evaluations/s at the best time, at the median time)."""
    return n / min(times), n / statistics.median(times)


def fmt_rate(r: float) -> str:
    return f"{r:>14,.0f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="smaller batches and fewer repeats (~10-15 s)")
    ap.add_argument("--batch", type=int, default=None,
                    help="batch for sorted/compiled (default 1,000,000; quick 100,000)")
    ap.add_argument("--dense-batch", type=int, default=None, help="batch for dense (default 100,000; quick 20,000)")
    ap.add_argument("--fuzzylite-n", type=int, default=None, help="pyfuzzylite samples (default 20,000; quick 2,000)")
    ap.add_argument("--skfuzzy-n", type=int, default=None, help="scikit-fuzzy samples (default 200; quick 50)")
    ap.add_argument("--torchfis-n", type=int, default=None,
                    help="torch-fis samples (default: --fuzzylite-n; also timed at 2,000 when larger)")
    ap.add_argument("--repeats", type=int, default=None, help="timed repeats per engine (default 5; quick 3)")
    ap.add_argument("--no-compile", action="store_true", help="skip the compiled route")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    q = args.quick
    batch = args.batch or (100_000 if q else 1_000_000)
    dense_batch = args.dense_batch or (20_000 if q else 100_000)
    n_fl = args.fuzzylite_n or (2_000 if q else 20_000)
    n_sk = args.skfuzzy_n or (50 if q else 200)
    n_tf = args.torchfis_n or n_fl
    repeats = args.repeats or (3 if q else 5)
    rep_slow = min(repeats, 3)  # dense and the reference engines: at most 3 timed repeats

    torch.set_num_threads(THREADS)
    print("SocialFIS evaluations per second (CPU), thesis-initial preset, centroid resolution", RESOLUTION)
    print(f"torch {torch.__version__}, torch.set_num_threads({THREADS}) -> get_num_threads() = "
          f"{torch.get_num_threads()}, os.cpu_count() = {os.cpu_count()}, {platform.machine()}, "
          f"python {platform.python_version()}")
    print(f"load average (1/5/15 min) at start: {' '.join(f'{v:.2f}' for v in os.getloadavg())} "
          "(other processes on the machine make the timings noisy; best-of-N is the figure to trust)")
    print(f"mode: {'quick' if q else 'full'}; seed {args.seed}; warm-up once at the timed size, then "
          f"{repeats} timed repeats ({rep_slow} for dense / pyfuzzylite / scikit-fuzzy / torch-fis); "
          "rate = samples / time, best (min time) and median")
    print("inputs: gender ~ U[0,1], distance ~ U[0,8] m, relationship ~ U[0,1], float32, torch.inference_mode()")
    print()

    n_all = max(batch, dense_batch, n_fl, n_sk, n_tf)
    x_all = make_inputs(n_all, args.seed)
    rows: list[tuple[str, int, float, float]] = []  # (engine, n, best rate, median rate)
    notes: dict[str, str] = {}  # engine -> printed after its table row
    outputs: dict[str, torch.Tensor] = {}
    modules: dict[str, tp.SocialFIS] = {}
    compile_line = None

    methods = ["sorted", "dense"] + ([] if args.no_compile else ["compiled"])
    for method in methods:
        fis = tp.SocialFIS.from_preset("thesis-initial", method=method, resolution=RESOLUTION)
        n = dense_batch if method == "dense" else batch
        xs = [x[:n] for x in x_all]
        with torch.inference_mode():
            if method == "compiled":
                t0 = time.perf_counter()
                fis(*xs)  # compiles (dynamic shapes) at the timed size
                first = time.perf_counter() - t0
                times, y = timed(lambda fis=fis, xs=xs: fis(*xs), repeats)
                compile_line = (f"compiled: first call {first:.2f} s (includes torch.compile); "
                                f"compile cost ~ first - median = {first - statistics.median(times):.2f} s "
                                "(inductor's on-disk cache can shorten later runs)")
            else:
                times, y = timed(lambda fis=fis, xs=xs: fis(*xs), rep_slow if method == "dense" else repeats)
        outputs[method] = y
        modules[method] = fis
        best, med = rate(n, times)
        rows.append((f"torchprox {method}", n, best, med))
        print(f"  timed torchprox {method:<8} n={n:>9,}  times (s): " + ", ".join(f"{t:.3f}" for t in times))

    # ---------------------------------------------------------------- pyfuzzylite
    fis_ref = tp.SocialFIS.from_preset("thesis-initial", resolution=RESOLUTION)
    with tempfile.TemporaryDirectory() as tmp:
        engine, fl_version = fuzzylite_engine(fis_ref, tmp)

    def run_fuzzylite(xs: list[np.ndarray]) -> np.ndarray:
        for name, arr in zip(("gender", "distance", "relationship"), xs, strict=False):
            engine.input_variable(name).value = arr
        engine.process()
        return np.array(engine.output_variable("lateral_spread").value, dtype=np.float64, copy=True)

    # its vectorised engine holds (samples x resolution) float64 arrays, so its per-sample rate
    # drops once those leave the cache: in a full run it is also timed at 2,000 samples, for
    # information (the target is judged at --fuzzylite-n, 20,000 by default)
    fl_sizes = [n_fl] + ([2_000] if n_fl > 2_000 else [])
    fl_rate = fl_rate_small = None
    for n in fl_sizes:
        xs_fl = [x[:n].double().numpy() for x in x_all]  # the same float32 values, as float64
        times, y = timed(lambda xs_fl=xs_fl: run_fuzzylite(xs_fl), rep_slow)
        best, med = rate(n, times)
        rows.append((f"pyfuzzylite {fl_version}", n, best, med))
        print(f"  timed pyfuzzylite        n={n:>9,}  times (s): " + ", ".join(f"{t:.3f}" for t in times))
        if n == n_fl:
            fl_rate, y_fl = best, y
        else:
            fl_rate_small = best

    # ---------------------------------------------------------------- scikit-fuzzy
    sim, names, out_name, sk_version = skfuzzy_simulation(fis_ref)
    xs_sk = [x[:n_sk].double().numpy() for x in x_all]

    def run_skfuzzy() -> np.ndarray:
        out = np.empty(n_sk)
        for i in range(n_sk):
            for name, arr in zip(names, xs_sk, strict=False):
                sim.input[name] = float(arr[i])
            sim.compute()
            out[i] = sim.output[out_name]
        return out

    times, y_sk = timed(run_skfuzzy, rep_slow)
    best, med = rate(n_sk, times)
    rows.append((f"scikit-fuzzy {sk_version}", n_sk, best, med))
    print(f"  timed scikit-fuzzy       n={n_sk:>9,}  times (s): " + ", ".join(f"{t:.3f}" for t in times))

    # ---------------------------------------------------------------- torch-fis
    try:
        tf_sys, tf_version = torchfis_system(fis_ref)
        tf_stock, _ = torchfis_system(fis_ref, midpoints=False)
    except ImportError as exc:
        tf_sys = None
        print(f"  torch-fis: skipped (not installed: {exc}; pip install --no-deps torch-fis==0.2.0)")
    if tf_sys is not None:
        def run_torchfis(xs: list[torch.Tensor], system=tf_sys) -> torch.Tensor:
            return system(dict(zip(fis_ref.input_names, xs, strict=False)))

        # correctness first, on separately seeded samples: a peer whose answers differ is not a peer
        xs_chk = list(make_inputs(TORCHFIS_CHECK_N, args.seed + 1))
        with torch.inference_mode():
            y_ref = modules["sorted"](*xs_chk).double()
            tf_diff = (run_torchfis(xs_chk).double() - y_ref).abs().max().item()
            tf_stock_diff = (run_torchfis(xs_chk, tf_stock).double() - y_ref).abs().max().item()
        tf_note = f"max |diff| vs sorted {tf_diff:.2g} m ({TORCHFIS_CHECK_N:,} samples)"
        print(f"  check torch-fis vs torchprox sorted ({TORCHFIS_CHECK_N:,} samples, seed {args.seed + 1}): "
              f"max |diff| {tf_diff:.3g} m with the midpoint grid; {tf_stock_diff:.3g} m with torch-fis's "
              "stock end-point grid linspace(lo, hi, J) (info)")
        tf_sizes = [n_tf] + ([2_000] if n_tf > 2_000 else [])
        for n in tf_sizes:
            xs_tf = [x[:n] for x in x_all]
            with torch.inference_mode():
                times, y = timed(lambda xs_tf=xs_tf: run_torchfis(xs_tf), rep_slow)
            best, med = rate(n, times)
            name = f"torch-fis {tf_version}"
            rows.append((name, n, best, med))
            notes[name] = tf_note
            print(f"  timed torch-fis          n={n:>9,}  times (s): " + ", ".join(f"{t:.3f}" for t in times)
                  + f"   {tf_note}")
            if n == n_tf:
                y_tf = y.double().numpy()
    print()

    # ---------------------------------------------------------------- table
    by_name = {r[0]: r for r in rows}
    sorted_rate = by_name["torchprox sorted"][2]
    compiled_rate = by_name["torchprox compiled"][2] if "torchprox compiled" in by_name else None
    head = f"{'engine':<22} {'samples':>10} {'evals/s (best)':>15} {'evals/s (median)':>17} {'sorted/engine':>14}"
    head += f" {'compiled/engine':>16}" if compiled_rate else ""
    print(head)
    print("-" * len(head))
    for name, n, best, med in rows:
        line = f"{name:<22} {n:>10,} {fmt_rate(best):>15} {fmt_rate(med):>17} {sorted_rate / best:>13.1f}x"
        line += f" {compiled_rate / best:>15.1f}x" if compiled_rate else ""
        print(line + (f"   {notes[name]}" if name in notes else ""))
    print("(ratios use the best-time rates; torchprox rows are per-second rates at their own batch sizes)")
    if compile_line:
        print(compile_line)
    print()

    # ---------------------------------------------------------------- agreement
    print("agreement with torchprox on the reference engines' own samples (max |diff|, metres):")
    n_chk = max(n_fl, n_sk, n_tf if tf_sys is not None else 0)
    with torch.inference_mode():
        ref = {m: fis(*(x[:n_chk] for x in x_all)).double().numpy() for m, fis in modules.items()}
    for m, y in ref.items():
        tf_part = "" if tf_sys is None else f"   vs torch-fis ({n_tf:,} samples): {np.abs(y[:n_tf] - y_tf).max():.3g}"
        print(f"  torchprox {m:<8} vs pyfuzzylite ({n_fl:,} samples): {np.abs(y[:n_fl] - y_fl).max():.3g}   "
              f"vs scikit-fuzzy ({n_sk:,} samples): {np.abs(y[:n_sk] - y_sk).max():.3g}{tf_part}")
    n_cmp = min(len(y) for y in outputs.values())
    base = outputs["sorted"][:n_cmp].double()
    for m, y in outputs.items():
        if m != "sorted":
            print(f"  torchprox {m} vs sorted (first {n_cmp:,} timed samples): "
                  f"{(y[:n_cmp].double() - base).abs().max().item():.3g}")
    fl_ok = np.abs(ref["sorted"][:n_fl] - y_fl).max() <= 1e-5
    sk_ok = np.abs(ref["sorted"][:n_sk] - y_sk).max() <= 1e-3
    print(f"  pyfuzzylite within 1e-5: {'yes' if fl_ok else 'NO'}; scikit-fuzzy within 1e-3: {'yes' if sk_ok else 'NO'}"
          " (skfuzzy integrates its centroid piecewise-linearly, fuzzylite and torchprox by midpoint sums)")
    if tf_sys is not None:
        tf_ok = max(tf_diff, np.abs(ref["sorted"][:n_tf] - y_tf).max()) <= 1e-5
        print(f"  torch-fis within 1e-5 (its check and its timed samples): {'yes' if tf_ok else 'NO: not a peer'}"
              " (float32 sums on the same midpoints, its grid from linspace)")
    else:
        print("  torch-fis: skipped (not installed)")
    print()

    # ---------------------------------------------------------------- targets
    print(f"targets: >= {TARGET_RATE:,} FIS evals/s and >= {TARGET_VS_FUZZYLITE:.0f}x pyfuzzylite (best-time rates)")
    for m, r in (("sorted", sorted_rate), ("compiled", compiled_rate)):
        if r is None:
            print(f"  torchprox {m:<8}: skipped (--no-compile)")
            continue
        a = "PASS" if r >= TARGET_RATE else "FAIL"
        b = "PASS" if r / fl_rate >= TARGET_VS_FUZZYLITE else "FAIL"
        print(f"  torchprox {m:<8}: {r:,.0f} evals/s -> {a};  {r / fl_rate:,.0f}x pyfuzzylite "
              f"({n_fl:,} samples) -> {b}")
        if fl_rate_small:
            c = "PASS" if r / fl_rate_small >= TARGET_VS_FUZZYLITE else "FAIL"
            print(f"  {'':<19} (info: {r / fl_rate_small:,.0f}x pyfuzzylite at its faster 2,000-sample rate -> {c})")
    print(f"load average (1/5/15 min) at end: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    main()
