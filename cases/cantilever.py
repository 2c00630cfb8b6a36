"""Cantilever of Ladeveze, Nedjar & Reynier (1994), Fig. 1: I of element 8 doubled.

15 frame elements (bar + Euler-Bernoulli bending), L = 1.80 m, A = 1e-4 m^2,
I = 8.33e-10 m^4, E = 2e11 Pa, rho = 7800 kg/m^3, clamped at node 0, element
k joins nodes k-1 and k (element 8 joins nodes 7-8, as in the paper).  Lumped
mass, as in the paper's examples.

Measured DOFs: the paper measures 7 translational DOFs but does not list them;
we take the transverse displacement uy at every second node, 3, 5, ..., 15
(tip included), which spreads the sensors over the span.  5 modes.

``NOISE`` selects the data: ``None`` noise-free, or (frequency, shape)
relative standard deviations; the paper's level is PAPER_NOISE = (0.02, 0.10).
Run:  cre-nlp run cases/cantilever.py   (or python cases/cantilever.py)
"""
from cre_nlp import Frame2D, Staged, update
from cre_nlp.data import PAPER_NOISE, simulate_test  # noqa: F401  (PAPER_NOISE: for users' edits)

NOISE = None
SEED = 0

# %% Structure (the initial FE model)
model = Frame2D.beam(length=1.80, n_elements=15, E=2e11, A=1e-4, I=8.33e-10, rho=7800, clamp=0,
                     mass="lumped", name="cantilever (Ladeveze et al. 1994, Fig. 1)")

# %% Simulated "real" structure and its measured modes
real = model.with_factors({(8, "I"): 2.0})
sensors = [(n, "uy") for n in (3, 5, 7, 9, 11, 13, 15)]
test = simulate_test(real, sensors=sensors, n_modes=5, noise=NOISE or (0.0, 0.0), seed=SEED)

# %% Update: r = 0.1 (the paper's) on exact data; with noise the stated std
# weights the shape residuals and r = 0.5 (see Staged)
strategy = Staged()


def run(progress=None):
    # noise-free data are stated exact (update would otherwise assume 0.5 % / 3 %)
    return update(model, test, strategy=strategy, progress=progress, noise=(0.0, 0.0) if NOISE is None else None)


if __name__ == "__main__":
    print(run(progress=print).summary())
