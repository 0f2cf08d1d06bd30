from shapegrasp.app.cli import main

raise SystemExit(main())
