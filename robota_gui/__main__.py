"""`python -m robota_gui` is the same as the `robota-gui` command."""

from robota_gui.cli import main

raise SystemExit(main())
