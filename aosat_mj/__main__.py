from aosat_mj.apps.cli import main

raise SystemExit(main())
