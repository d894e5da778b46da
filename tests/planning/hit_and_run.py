"""Points drawn inside a polytope, for the certificate tests: any coefficient vector meeting a
segment's rows must keep the pad in view, not only the optimiser's."""

import numpy as np


def inside_samples(A, b, c0, rng, count):
    """Hit-and-run points of {c : A c <= b} from the point c0 inside it."""
    out, c = [], c0.copy()
    for _ in range(count * 3):
        d = rng.normal(size=c.size)
        d /= np.linalg.norm(d)
        Ad, slack = A @ d, b - A @ c
        with np.errstate(divide="ignore"):
            steps = slack / Ad
        hi = np.min(steps[Ad > 0]) if np.any(Ad > 0) else 1.0
        lo = np.max(steps[Ad < 0]) if np.any(Ad < 0) else -1.0
        c = c + rng.uniform(lo, hi) * d
        out.append(c.copy())
    return out[::3]
