"""Files: what cre_nlp reads and writes; anything wrong in a file is a one-line ``InputError``.

Models and test data
    ``models``        model files: plane and space frames (JSON, one parser for both), or FE matrices;
                      ``load_model`` chooses the reader by content
    ``testfiles``     test files of measured modes (JSON, or UFF and MATLAB by extension): ``load_test``
    ``matrices``      matrix models (K0, M0 and substructures from other codes' FE matrices)
                      and test data kept in MATLAB files
    ``matrix_files``  one matrix file: Matrix Market, MATLAB v4-v7, Nastran OP4; DOF and node tables
    ``matrix_export`` a ``ParametricModel`` written as a matrix model
    ``uff``           measured modes from universal files (datasets 55, 15/2411, 18/2420, 164), and back
    ``uff_nodes``     a universal file's coordinate systems and nodes, mapped onto a model's nodes
    ``uff_format``    a universal file split into datasets and checked before pyuff reads it

Records (the input of identification, ``cre_nlp.identify``)
    ``records``       time records in CSV, NumPy .npy / .npz and UFF files, read and written
    ``record_uff``    records (time responses, FRFs) in UFF datasets 58
    ``record_checks`` the checks every record file gets: samples, time axis, sampling rate
    ``sensors``       the sensors file: which channel measures which model DOF

Building blocks
    ``jsonfile``      reading JSON files and checking their items
    ``files``         reading a file's bytes with a size limit
    ``outputs``       output paths checked before the work starts; files replaced whole or not at all

The names below are the ones a script needs; the modules hold the rest.
"""
from cre_nlp.io.matrices import load_mat_test, load_matrix_model
from cre_nlp.io.matrix_export import export_matrix_model
from cre_nlp.io.models import load_model, save_model
from cre_nlp.io.records import read_records, write_records
from cre_nlp.io.sensors import check_against_model, read_sensors, sensors_from_records
from cre_nlp.io.testfiles import load_test, save_test
from cre_nlp.io.uff import load_test_uff, save_test_uff
from cre_nlp.io.uff_format import UFFWarning

__all__ = ["UFFWarning", "check_against_model", "export_matrix_model", "load_mat_test", "load_matrix_model",
           "load_model", "load_test", "load_test_uff", "read_records", "read_sensors", "save_model", "save_test",
           "save_test_uff", "sensors_from_records", "write_records"]
