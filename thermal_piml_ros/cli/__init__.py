"""The ``thermal-piml`` console script: the command table (:mod:`.main`), a module per command."""
