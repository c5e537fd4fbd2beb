"""The Prospero challenge (libfive/Fidget): a 7 866-instruction field program as a Shape.

    .venv/bin/python benchmarks/prospero.py [--vm ../shared/data/prospero.vm] [--json OUT] [--png OUT]

Printed (one process; ratios measured in the same run):

1. Loading: ``volcsg.load_program`` on the challenge's file, and on a generated
   100 000-line program (seconds, peak Python memory by tracemalloc).
2. The section at 1024 x 1024: ``volcsg.slice`` (warm, best of 5) against the
   challenge's own numpy renderer (every instruction on every pixel, here row-chunked
   in 128-row slabs so it fits in memory), the ratio, the pixels that differ, and the
   length of the tape each quadtree level hands on (the whole program: 7 592 after
   identical rows are shared).
3. The text as a solid: the program intersected with the slab ``|z| <= 0.025`` (one
   formula), sampled at 2/1024, meshed and proven watertight by manifold3d; seconds per
   step, faces, components, and the octree's tape lengths per level.

The challenge's file is read from ``--vm`` (default ``../shared/data/prospero.vm``
next to the repository); it is not part of the repository.
"""
from __future__ import annotations

import argparse
import json
import os
import time
import tracemalloc
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_VM = ROOT.parent / "shared" / "data" / "prospero.vm"


def numpy_renderer(text, n, rows=128):
    """The challenge's reference renderer (``prospero.py`` of the challenge, the same
    operations on ``numpy.meshgrid(linspace(-1, 1, n), -linspace(-1, 1, n))``), over
    slabs of ``rows`` image rows; True where the field is < 0 (inside)."""
    space = np.linspace(-1.0, 1.0, n)
    lines = [ln.split() for ln in text.strip().split("\n") if ln and not ln.startswith("#")]
    image = np.zeros((n, n), dtype=bool)
    for r0 in range(0, n, rows):
        x, y = np.meshgrid(space, -space[r0:r0 + rows])
        v = {}
        for out, op, *args in lines:
            if op == "var-x":
                v[out] = x
            elif op == "var-y":
                v[out] = y
            elif op == "const":
                v[out] = float(args[0])
            elif op == "add":
                v[out] = v[args[0]] + v[args[1]]
            elif op == "sub":
                v[out] = v[args[0]] - v[args[1]]
            elif op == "mul":
                v[out] = v[args[0]] * v[args[1]]
            elif op == "max":
                v[out] = np.maximum(v[args[0]], v[args[1]])
            elif op == "min":
                v[out] = np.minimum(v[args[0]], v[args[1]])
            elif op == "neg":
                v[out] = -v[args[0]]
            elif op == "square":
                v[out] = v[args[0]] * v[args[0]]
            elif op == "sqrt":
                v[out] = np.sqrt(v[args[0]])
            else:
                raise SystemExit(f"unknown opcode {op!r}")
        image[r0:r0 + rows] = v[out] < 0
    return image


def long_program(path, lines=100_000):
    """A union (min) of discs on a spiral, ``lines`` lines long."""
    with open(path, "w") as f:
        f.write("x var-x\ny var-y\nr const 0.0004\n")
        k, n = 0, 3
        acc = None
        while n + 7 <= lines:
            t = k * 0.01
            cx, cy = 0.9 * np.cos(t) * k / 15_000, 0.9 * np.sin(t) * k / 15_000
            f.write(f"a{k} const {cx!r}\nb{k} const {cy!r}\nu{k} sub x a{k}\nv{k} sub y b{k}\n"
                    f"p{k} square u{k}\nq{k} square v{k}\nd{k} add p{k} q{k}\n")
            n += 7
            d = f"e{k}"
            f.write(f"{d} sub d{k} r\n")
            n += 1
            if acc is not None:
                f.write(f"m{k} min {acc} {d}\n")
                n += 1
                d = f"m{k}"
            acc = d
            k += 1
    return n


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--vm", default=str(DEFAULT_VM))
    ap.add_argument("--json")
    ap.add_argument("--png")
    ap.add_argument("--resolution", type=int, default=1024)
    args = ap.parse_args()
    import volcsg
    from volcsg.shapes.ops_kernel import workers  # noqa: F401  (loads numba before timing)

    if not os.path.exists(args.vm):
        raise SystemExit(f"{args.vm}: the challenge's program is not there (give --vm PATH)")
    text = Path(args.vm).read_text()
    fig = {"machine_cores": os.cpu_count()}
    bounds = ([-1.0, -1.0, -0.03], [1.0, 1.0, 0.03])

    # 1. loading
    volcsg.load_program(args.vm, bounds=bounds)               # warm (numba's allocator)
    t = time.perf_counter()
    prog = volcsg.load_program(args.vm, bounds=bounds)
    fig["load_s"] = time.perf_counter() - t
    fig["instructions_file"] = sum(1 for ln in text.splitlines() if ln and not ln.startswith("#"))
    fig["instructions_tape"] = len(prog.tape)
    fig["registers"] = prog.tape.registers
    tmp = ROOT / "benchmarks" / ".long_program.vm"
    n = long_program(tmp)
    t = time.perf_counter()
    long = volcsg.load_program(tmp, bounds=bounds)
    secs = time.perf_counter() - t
    tracemalloc.start()                     # a second load for the memory (tracemalloc slows Python)
    volcsg.load_program(tmp, bounds=bounds)
    fig["long_program"] = {"lines": n, "load_s": secs, "tape": len(long.tape),
                           "peak_mib": tracemalloc.get_traced_memory()[1] / 2 ** 20}
    tracemalloc.stop()
    tmp.unlink()
    print(f"load: {fig['instructions_file']} instructions in {fig['load_s'] * 1e3:.0f} ms -> tape of "
          f"{fig['instructions_tape']} rows, {fig['registers']} registers; a {n}-line program in "
          f"{fig['long_program']['load_s']:.2f} s (target < 1 s), peak {fig['long_program']['peak_mib']:.0f} MiB "
          "of Python memory")

    # 2. the section
    res = args.resolution
    volcsg.slice(prog, res, bounds=bounds)                                  # warm
    best, stats = np.inf, None
    for _ in range(5):
        st = {}
        img = volcsg.slice(prog, res, bounds=bounds, stats=st)
        if st["seconds"] < best:
            best, stats = st["seconds"], st
    t = time.perf_counter()
    ref = numpy_renderer(text, res)
    ref_s = time.perf_counter() - t
    differ = int((ref != img).sum())
    fig["slice"] = {"resolution": res, "seconds": best, "numpy_s": ref_s, "ratio": ref_s / best,
                    "differing_pixels": differ, "differing_share": differ / img.size,
                    "levels": stats["levels"], "tiles": stats["tiles"], "mean_tape": stats["mean_tape"]}
    print(f"slice {res}^2: {best * 1e3:.1f} ms (best of 5) vs the challenge's numpy renderer {ref_s:.2f} s: "
          f"{ref_s / best:.0f}x (target >= 100x); {differ} pixels differ ({100 * differ / img.size:.4f} %, "
          f"target <= 0.01 %)")
    print("  quadtree: " + ", ".join(f"{lv}-px tiles undecided {t}, hand on tapes of {m:.0f}"
                                     for lv, t, m in zip(stats["levels"], stats["tiles"], stats["mean_tape"]))
          + f" (whole tape {len(prog.tape)})")
    if args.png:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        plt.imsave(args.png, ~img, cmap="gray")
        print(f"  wrote {args.png}")

    # 3. the plate
    plate = prog & volcsg.formula("0.025 - abs(z)", bounds=bounds)
    h = 2.0 / 1024
    volcsg.validate(volcsg.mesh(volcsg.sample(volcsg.formula("0.5 - sqrt(x*x + y*y + z*z)",
                                                            bounds=([-0.6] * 3, [0.6] * 3)), 0.05)))
    t0 = time.perf_counter()
    g = volcsg.sample(plate, h)
    t1 = time.perf_counter()
    m = volcsg.mesh(g)
    t2 = time.perf_counter()
    rep = volcsg.validate(m)
    t3 = time.perf_counter()
    fig["plate"] = {"voxel_size": h, "sample_s": t1 - t0, "mesh_s": t2 - t1, "validate_s": t3 - t2,
                    "total_s": t3 - t0, "ok": rep.ok, "faces": len(m.faces), "components": rep.components,
                    "genus": rep.genus, "active_blocks": g.stats["active_blocks"],
                    "tape_lengths": g.stats["tape_lengths"]}
    print(f"plate at 2/1024: sample {t1 - t0:.2f} s, mesh {t2 - t1:.2f} s, validate {t3 - t2:.2f} s = "
          f"{t3 - t0:.2f} s (target < 10 s); watertight {rep.ok}, {len(m.faces)} faces, "
          f"{rep.components} components")
    print("  octree: " + ", ".join(f"{lv['edge']}-voxel nodes {lv['nodes']} -> tapes of {lv['mean_tape']:.0f}"
                                   for lv in g.stats["tape_lengths"]["levels"]))
    if args.json:
        Path(args.json).write_text(json.dumps(fig, indent=1) + "\n")
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
