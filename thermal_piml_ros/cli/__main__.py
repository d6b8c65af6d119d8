"""``python -m thermal_piml_ros.cli``: the ``thermal-piml`` console script."""
from thermal_piml_ros.cli.main import main

raise SystemExit(main())
