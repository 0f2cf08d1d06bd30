from shapegrasp.cli import main

raise SystemExit(main())
