from vfopt.cli import main

raise SystemExit(main())
