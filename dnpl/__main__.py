"""`python -m dnpl` is the `dnpl` command."""

from dnpl.cli import main

raise SystemExit(main())
