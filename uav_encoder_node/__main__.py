import sys

from uav_encoder_node.node import main

sys.exit(main())
