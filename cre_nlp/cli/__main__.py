"""``python -m cre_nlp.cli``: the ``cre-nlp`` command line."""
from cre_nlp.cli.app import main

raise SystemExit(main())
