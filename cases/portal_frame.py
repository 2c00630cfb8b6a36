"""A steel portal frame with a flexible beam-to-column joint: ``cre-nlp run cases/portal_frame.py``.

Our own benchmark structure (not from the paper), for the diagnose command:
two 3 m columns and a 4 m beam, HEA 200 steel sections (A = 53.8 cm^2,
I = 3692 cm^4, E = 210 GPa, rho = 7850 kg/m^3), both bases clamped, 6
elements per column and 8 in the beam, lumped mass.

Nodes: left column 0 (base, x = 0) .. 6 (top), beam 6 .. 14, right column
14 (top) .. 20 (base, x = 4 m).  Elements 1-6 left column, 7-14 beam,
15-20 right column.

Simulated real structure: the joint of the beam (element 7) to the top of
the left column (node 6) is semi-rigid, k = 5 EI/L_beam = 9.7e6 N m/rad --
an error the model cannot express with its element parameters (a
model-form error).  Measured: 6 modes at 14 sensors (horizontal at three
heights of each column, vertical at eight beam nodes), moderate noise (0.5 %
on frequencies, 3 % on shape components, seed 0).

The script runs ``diagnose``: verdict, ranked hypotheses (element I/A, point
masses, support springs, flexible joints), the extended model and the gain,
including the held-out highest mode.
"""
from cre_nlp import diagnose
from cre_nlp.data import MODERATE_NOISE, simulate_test
from cre_nlp.lab import PORTAL, PORTAL_MODES, PORTAL_SENSORS, portal

SEED = 0
NOISE = MODERATE_NOISE
EI = PORTAL["E"] * PORTAL["I"]
HIDDEN = (6, 7, 5 * EI / PORTAL["span"])  # (node, element, k_rot N m/rad): 9.7e6 N m/rad

# %% Structure
model = portal()

# %% Simulated real structure and its measured modes
real = model.with_hinges([HIDDEN])
test = simulate_test(real, sensors=list(PORTAL_SENSORS), n_modes=PORTAL_MODES, noise=NOISE, seed=SEED)


# %% Diagnose
def run(progress=None):
    return diagnose(model, test, progress=progress)


if __name__ == "__main__":
    print(run(progress=print).summary())
