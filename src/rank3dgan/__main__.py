from rank3dgan.cli import main

raise SystemExit(main())
