import sys

from channel_sim_node.node import main

sys.exit(main())
