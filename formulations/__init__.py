"""NLP formulations of the CRE updating problem, one module each."""
