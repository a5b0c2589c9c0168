import sys

from ugv_planner_node.node import main

sys.exit(main())
