"""Logistic regression in numpy, for the models the benches make (the stop spotter, the
cascade's confidence): deterministic, no extra dependency."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np


def fit_logistic(x: np.ndarray, y: np.ndarray, l2: float, balanced: bool = True,
                 steps: int = 50):
    """(mean, scale, weights, bias) of an L2-regularised logistic regression on standardised
    features (Newton's method). ``balanced``: the two classes weigh the same (a detector);
    otherwise every example does (a calibrated probability)."""
    mean, scale = x.mean(0), x.std(0) + 1e-6
    z = np.hstack([(x - mean) / scale, np.ones((len(x), 1))])
    pos = max(y.sum(), 1.0)
    sw = np.where(y > 0, len(y) / (2 * pos), len(y) / (2 * max(len(y) - pos, 1.0))) \
        if balanced else np.ones(len(y))
    w = np.zeros(z.shape[1])
    ridge = l2 * np.eye(len(w))
    ridge[-1, -1] = 0.0
    for _ in range(steps):
        p = 1.0 / (1.0 + np.exp(-z @ w))
        grad = z.T @ (sw * (p - y)) + ridge @ w
        hess = (z * (sw * p * (1 - p))[:, None]).T @ z + ridge
        step = np.linalg.solve(hess, grad)
        w -= step
        if np.max(np.abs(step)) < 1e-7:
            break
    return mean, scale, w[:-1], float(w[-1])


def predict(model, x: np.ndarray) -> np.ndarray:
    mean, scale, weights, bias = model
    return 1.0 / (1.0 + np.exp(-(((x - mean) / scale) @ weights + bias)))


def model_command(prog: str, doc: str, count: str, default: int, minimum: int, seed: int,
                  out: Path, make, write, argv: list[str] | None = None) -> int:
    """The command line of a model-making module: ``--COUNT N --seed S --out FILE``. ``make(n,
    seed, progress)`` builds the model, ``write(model, path)`` saves it. A count under
    ``minimum`` or an output folder that is not there is refused at once (exit 2), before the
    minutes of work; a file that cannot be written is one line too (exit 1)."""
    ap = argparse.ArgumentParser(prog=prog, description=doc)
    ap.add_argument(f"--{count}", type=int, default=default, dest="count")
    ap.add_argument("--seed", type=int, default=seed)
    ap.add_argument("--out", type=Path, default=out)
    args = ap.parse_args(argv)
    if args.count < minimum:
        ap.error(f"--{count} must be at least {minimum}, not {args.count}")
    if not args.out.parent.is_dir():
        ap.error(f"--out: no folder {args.out.parent}")
    model = make(args.count, args.seed, lambda line: print(line, file=sys.stderr, flush=True))
    try:
        write(model, args.out)
    except OSError as exc:
        print(f"{prog}: cannot write {args.out}: {exc.strerror or exc}", file=sys.stderr)
        return 1
    print(f"wrote {args.out}")
    return 0
