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
from cre_nlp import Element, Frame2D
from cre_nlp.diagnose import diagnose
from cre_nlp.testdata import MODERATE_NOISE, simulate_test

E, RHO = 2.1e11, 7850.0
A, I = 53.8e-4, 3692e-8  # HEA 200
H, SPAN = 3.0, 4.0
N_COL, N_BEAM = 6, 8
SEED = 0
NOISE = MODERATE_NOISE


def portal(n_col=N_COL, n_beam=N_BEAM):
    """The nominal portal frame as a Frame2D."""
    nodes, elements = {}, []
    for k in range(n_col + 1):  # left column, bottom to top
        nodes[k] = (0.0, H * k / n_col)
    for k in range(1, n_beam + 1):  # beam, left to right
        nodes[n_col + k] = (SPAN * k / n_beam, H)
    top_right = n_col + n_beam
    for k in range(1, n_col + 1):  # right column, top to bottom
        nodes[top_right + k] = (SPAN, H * (1 - k / n_col))
    order = list(range(top_right + n_col + 1))
    for e in range(len(order) - 1):
        elements.append(Element(e + 1, (order[e], order[e + 1]), E, A, I, RHO))
    base_right = top_right + n_col
    return Frame2D(nodes=nodes, elements=tuple(elements),
                   supports={0: ("ux", "uy", "rz"), base_right: ("ux", "uy", "rz")},
                   name="steel portal frame (HEA 200)")


#: sensors: ux at three heights of each column, uy at the beam's inner nodes
SENSORS = ([(n, "ux") for n in (2, 4, 6)] + [(n, "uy") for n in range(7, 14)] + [(14, "uy")]
           + [(n, "ux") for n in (16, 18, 14)])
EI = E * I
HIDDEN = {"hinge": (6, 7, 5 * EI / SPAN)}  # (node, element, k_rot N m/rad)

# %% Structure
model = portal()

# %% Simulated real structure and its measured modes
real = model.with_hinges([HIDDEN["hinge"]])
test = simulate_test(real, sensors=SENSORS, n_modes=6, noise=NOISE, seed=SEED)


# %% Diagnose
def run(progress=None):
    return diagnose(model, test, progress=progress)


if __name__ == "__main__":
    print(run(progress=print).summary())
