"""The lab: benchmark structures with hidden effects, and the study runner.

Structures (``lab.structures``), shared by the tests and the studies:

* ``cantilever()``, ``portal()``, ``space_frame()``, ``building(bays, storeys)``
  and ``space_building(...)``, with their sensors (``CANTILEVER_SENSORS``,
  ``PORTAL_SENSORS``, ``SPACE_SENSORS``, ``building_sensors(bays, storeys)``),
  mode counts (``CANTILEVER_MODES``, ``PORTAL_MODES``, ``SPACE_MODES``) and
  ``PORTAL`` (the portal's dimensions); ``STRUCTURES``: name -> (maker, sensors,
  modes);
* ``Effect``: one hidden cause in the "real" structure and what a diagnosis must
  report; ``EFFECTS``: the benchmark's effects; ``simulated(effect, noise, seed)``:
  the nominal model and a test simulated on the structure with the effect.

A braced steel space frame given as FE matrices (``lab.braced``): ``braced_frame()``
(2 x 2 bays x 4 storeys, a diagonal brace in every facade bay), ``braced_model()`` (its
40 stiffness substructures as a ``ParametricModel``: each brace, each storey's columns,
each floor's beams), ``braced_real(removed, released)`` (braces at factor 0 and
beam-column joints hinged), ``braced_test(...)`` (its modes at ``BRACED_SENSORS``, with
channel noise), ``braced_sensors``, ``braced_joint``, ``brace_members`` and
``BRACED_MODES``.

Studies (``lab.study``): a grid of independent, seeded runs, resumable, on any
executor (``cre-nlp study STUDY.py``):

* ``Study(name, grid, run, ...)``: the grid and the run function;
* ``execute(study, out_dir, ...)``: run the missing points, write
  ``results.jsonl``, ``results.csv`` and ``summary.md``;
* ``restrict(study, where)``: the study on a part of its grid;
* ``read_rows(out_dir)``: the rows written so far; ``run_key(point)``: a run's key.

The runner's pieces: ``lab.rows`` (the record and the table), ``lab.lock`` (the
folder's lock), ``lab.executors`` (where runs execute), ``lab.progress`` and
``lab.summary``.
"""
from cre_nlp.lab.braced import (
                                BRACED_MODES,
                                BRACED_SENSORS,
                                brace_members,
                                braced_frame,
                                braced_joint,
                                braced_model,
                                braced_real,
                                braced_sensors,
                                braced_test,
)
from cre_nlp.lab.rows import read_rows, run_key
from cre_nlp.lab.structures import (
                                    CANTILEVER_MODES,
                                    CANTILEVER_SENSORS,
                                    EFFECTS,
                                    HEB260,
                                    PORTAL,
                                    PORTAL_MODES,
                                    PORTAL_SENSORS,
                                    SPACE_MODES,
                                    SPACE_SENSORS,
                                    STEEL_3D,
                                    STRUCTURES,
                                    Effect,
                                    building,
                                    building_sensors,
                                    cantilever,
                                    portal,
                                    simulated,
                                    space_building,
                                    space_frame,
                                    space_joint,
                                    space_sensors,
)
from cre_nlp.lab.study import Study, execute, restrict

__all__ = ["BRACED_MODES", "BRACED_SENSORS", "CANTILEVER_MODES", "CANTILEVER_SENSORS", "EFFECTS", "HEB260", "PORTAL",
           "PORTAL_MODES", "PORTAL_SENSORS", "SPACE_MODES", "SPACE_SENSORS", "STEEL_3D", "STRUCTURES", "Effect", "Study",
           "brace_members", "braced_frame", "braced_joint", "braced_model", "braced_real", "braced_sensors",
           "braced_test", "building", "building_sensors", "cantilever", "execute", "portal", "read_rows", "restrict",
           "run_key", "simulated", "space_building", "space_frame", "space_joint", "space_sensors"]
